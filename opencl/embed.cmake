# Embeds the device code into the host library as C strings (run with cmake -P).
# -DOUT=file.c -DLAYOUT=cl_layout.h -DDEVICE=adaptenv.cl -DKERNELS=adaptenv_kernels.cl
function(ae_hex_array var file)
  file(READ "${file}" hex HEX)
  string(LENGTH "${hex}" n)
  math(EXPR bytes "${n} / 2")
  string(REGEX REPLACE "([0-9a-f][0-9a-f])" "0x\\1," hex "${hex}")
  string(REGEX REPLACE "((0x[0-9a-f][0-9a-f],){16})" "\\1\n" hex "${hex}")
  set(${var} "${hex}" PARENT_SCOPE)
  set(${var}_BYTES ${bytes} PARENT_SCOPE)
endfunction()
ae_hex_array(L "${LAYOUT}")
ae_hex_array(D "${DEVICE}")
ae_hex_array(K "${KERNELS}")
math(EXPR DEV_LEN "${L_BYTES} + 1 + ${D_BYTES}")
file(WRITE "${OUT}.tmp"
"/* Generated from include/adaptenv/cl_layout.h and the .cl files in opencl/ by opencl/embed.cmake. */
#include <stddef.h>
extern const char ae__cl_device_source[];
extern const size_t ae__cl_device_source_length;
extern const char ae__cl_kernels_source[];
const char ae__cl_device_source[] = {
${L}
0x0a,
${D}
0x00};
const size_t ae__cl_device_source_length = ${DEV_LEN};
const char ae__cl_kernels_source[] = {
${K}
0x00};
")
configure_file("${OUT}.tmp" "${OUT}" COPYONLY)
file(REMOVE "${OUT}.tmp")
