// adaptenv_exr: decoding a part with the OpenEXR C++ library, for what the
// OpenEXRCore build cannot decode (DWAA/DWAB before 3.1.10). See
// envmap_exr_internal.h; envmap_exr.c chooses the part and channels and has
// already checked the header and that every chunk lies inside the file.
//
// - Reads through our own stream on the FILE* the C loader opened, so that an
//   OS read error (AE_ERROR_IO) stays distinguishable from a short or broken
//   file (AE_ERROR_CORRUPT_DATA), as in the C loader.
// - Every exception stays in here; nothing is printed.
// - Uses OpenEXR's global thread pool as the application set it up
//   (Imf::setGlobalThreadCount; by default no worker threads, so decoding
//   runs in the calling thread). The loader never changes that global state.

#define _FILE_OFFSET_BITS 64

#include "exr/envmap_exr_internal.h"

#include <IexBaseExc.h>
#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfIO.h>
#include <ImfInputPart.h>
#include <ImfMultiPartInputFile.h>
#include <ImfPartType.h>
#include <ImfTiledInputPart.h>

#include <sys/types.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <exception>
#include <new>
#include <string>

#if defined(_WIN32)
#define AE_FSEEK _fseeki64
typedef __int64 ae__off_t;
#else
#define AE_FSEEK fseeko
typedef off_t ae__off_t;
#endif

#define AE_FN "ae_envmap_load_exr"

namespace {

// strerror's buffer may be shared between threads; loads may run in
// parallel. strerror_r is the XSI (int) or the GNU (char *) variant; only
// one overload is used.
struct StrerrorResult {
  static const char *text(int rc, const char *buf) { return rc == 0 ? buf : "unknown error"; }
  static const char *text(const char *text, const char *) { return text; }
};

const char *errno_text(int err, char *buf, size_t size) {
#if defined(_WIN32)
  if (strerror_s(buf, size, err) != 0) std::snprintf(buf, size, "error %d", err);
  return buf;
#else
  return StrerrorResult::text(strerror_r(err, buf, size), buf);
#endif
}

// Reads req->file with seek + read; never past file_size (a short file is a
// corrupt one, reported as such by the exception OpenEXR turns this into).
class FileStream : public Imf::IStream {
 public:
  FileStream(FILE *file, int64_t size, const char *name)
      : Imf::IStream(name), file_(file), size_(size < 0 ? 0 : (uint64_t)size) {}

  bool read(char c[], int n) override {
    if (n < 0) throw Iex::InputExc("negative read size");
    if (pos_ > size_ || (uint64_t)n > size_ - pos_)
      throw Iex::InputExc("unexpected end of file");
    if (n > 0) {
      if (AE_FSEEK(file_, (ae__off_t)pos_, SEEK_SET) != 0) fail("cannot seek");
      size_t got = std::fread(c, 1, (size_t)n, file_);
      if (got != (size_t)n) {
        if (std::ferror(file_)) {
          std::clearerr(file_);
          fail("read error");
        }
        throw Iex::InputExc("unexpected end of file");  // the file shrank
      }
    }
    pos_ += (uint64_t)n;
    return pos_ < size_;
  }
  uint64_t tellg() override { return pos_; }
  void seekg(uint64_t pos) override { pos_ = pos; }
  void clear() override {}

  bool os_failed() const { return os_failed_; }

 private:
  [[noreturn]] void fail(const char *what) {
    int err = errno;
    os_failed_ = true;
    char text[128], buf[192];
    std::snprintf(buf, sizeof buf, "%s at offset %llu: %s", what, (unsigned long long)pos_,
                  errno_text(err, text, sizeof text));
    throw Iex::InputExc(buf);
  }

  FILE *file_;
  uint64_t size_;
  uint64_t pos_ = 0;
  bool os_failed_ = false;
};

// The request and the part's header disagree: the file changed since the C
// loader read it, or the C++ library reads its header differently. (Plain
// char buffers: std:: templates instantiated here would be exported, as
// libstdc++ gives them default visibility.)
struct Mismatch {
  char what[160];
};

Mismatch mismatch(const char *format, const char *arg = "") {
  Mismatch m;
  std::snprintf(m.what, sizeof m.what, format, arg);
  return m;
}

void check_header(const Imf::Header &h, const ae__exr_cxx_request *req,
                  const std::string *names) {
  if (h.hasType() && h.type() != (req->tiled ? Imf::TILEDIMAGE : Imf::SCANLINEIMAGE))
    throw mismatch("part type is %s", h.type().c_str());
  if (h.hasTileDescription() != (req->tiled != 0))
    throw mismatch(req->tiled ? "no tile description" : "unexpected tile description");
  const Imath::Box2i &dw = h.dataWindow();
  if (dw.min.x != req->min_x || dw.min.y != req->min_y ||
      (int64_t)dw.max.x - dw.min.x + 1 != req->width ||
      (int64_t)dw.max.y - dw.min.y + 1 != req->height)
    throw mismatch("different data window");
  for (int k = 0; k < req->channel_count; ++k) {
    const Imf::Channel *ch = h.channels().findChannel(names[k]);
    if (!ch) throw mismatch("no channel %s", names[k].c_str());
    if ((ch->type != Imf::HALF && ch->type != Imf::FLOAT) || ch->xSampling != 1 ||
        ch->ySampling != 1)
      throw mismatch("channel %s has another type or sampling", names[k].c_str());
  }
}

}  // namespace

extern "C" ae_status ae__exr_decode_part_cxx(const ae__exr_cxx_request *req) {
  if (!req || !req->file || !req->pixels || (req->channel_count != 1 && req->channel_count != 3) ||
      req->width <= 0 || req->height <= 0)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, AE_FN ": internal: bad C++ decode request");
  const char *path = req->path ? req->path : "";
  bool stream_failed = false;
  try {
    std::string names[3];
    for (int k = 0; k < req->channel_count; ++k)
      names[k].assign(req->channel_names[k], (size_t)req->channel_name_lengths[k]);

    FileStream stream(req->file, req->file_size, path);
    try {
      Imf::MultiPartInputFile file(stream);
      if (req->part < 0 || req->part >= file.parts())
        throw mismatch("no such part");
      const Imf::Header &h = file.header(req->part);
      check_header(h, req, names);

      const size_t nc = (size_t)req->channel_count;
      const size_t xs = nc * sizeof(float), ys = (size_t)req->width * nc * sizeof(float);
      const Imath::Box2i dw = h.dataWindow();
      Imf::FrameBuffer fb;
      for (size_t k = 0; k < nc; ++k)
        fb.insert(names[k], Imf::Slice::Make(Imf::FLOAT, req->pixels + k, dw, xs, ys));

      if (req->tiled) {
        Imf::TiledInputPart in(file, req->part);
        const Imath::Box2i lw = in.dataWindowForLevel(0, 0);
        if (lw != dw) throw mismatch("level (0, 0) is not the data window");
        in.setFrameBuffer(fb);
        in.readTiles(0, in.numXTiles(0) - 1, 0, in.numYTiles(0) - 1, 0, 0);
      } else {
        Imf::InputPart in(file, req->part);
        in.setFrameBuffer(fb);
        in.readPixels(dw.min.y, dw.max.y);
      }
    } catch (...) {
      stream_failed = stream.os_failed();
      throw;
    }
    return AE_SUCCESS;
  } catch (const Mismatch &m) {
    return ae_report_error(AE_ERROR_CORRUPT_DATA,
                           AE_FN ": '%s': part %d: the header as the OpenEXR C++ library reads "
                           "it differs (%s)",
                           path, req->part, m.what);
  } catch (const std::bad_alloc &) {
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                           AE_FN ": '%s': part %d: out of memory while decoding", path, req->part);
  } catch (const std::exception &e) {
    // OpenEXR rethrows what its decoding tasks threw as its own exceptions
    // with the original text; a std::bad_alloc shows only there.
    const char *what = e.what() ? e.what() : "";
    ae_status st = stream_failed                              ? AE_ERROR_IO
                   : dynamic_cast<const Iex::ErrnoExc *>(&e) ? AE_ERROR_IO
                   : std::strstr(what, "bad_alloc")          ? AE_ERROR_OUT_OF_MEMORY
                                                              : AE_ERROR_CORRUPT_DATA;
    return ae_report_error(st, AE_FN ": '%s': part %d%s: %s", path, req->part,
                           st == AE_ERROR_CORRUPT_DATA ? " is truncated or corrupt"
                           : st == AE_ERROR_IO         ? " cannot be read"
                                                       : "",
                           what);
  } catch (...) {
    return ae_report_error(stream_failed ? AE_ERROR_IO : AE_ERROR_CORRUPT_DATA,
                           AE_FN ": '%s': part %d: decoding failed (unknown exception)", path,
                           req->part);
  }
}
