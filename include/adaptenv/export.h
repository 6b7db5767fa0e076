/* adaptenv: symbol export and calling-convention macros. */
#ifndef ADAPTENV_EXPORT_H
#define ADAPTENV_EXPORT_H

#if defined(AE_STATIC_DEFINE)
#  define AE_API
#elif defined(_WIN32)
#  if defined(AE_BUILDING_LIBRARY)
#    define AE_API __declspec(dllexport)
#  else
#    define AE_API __declspec(dllimport)
#  endif
#elif defined(__GNUC__) || defined(__clang__)
#  define AE_API __attribute__((visibility("default")))
#else
#  define AE_API
#endif

#ifdef __cplusplus
#  define AE_EXTERN_C_BEGIN extern "C" {
#  define AE_EXTERN_C_END }
#else
#  define AE_EXTERN_C_BEGIN
#  define AE_EXTERN_C_END
#endif

#endif
