// Tests for ae_envmap_load_exr (adaptenv_exr). The reference files are
// written with the OpenEXR C++ library, an encoder independent of the
// OpenEXRCore decoder the loader uses; lossy files are also read back with the
// C++ library, whose output the loader must reproduce pixel for pixel (this
// catches misplaced pixels, which a loose tolerance alone would not).
// DWAA/DWAB files the Core cannot decode (before 3.1.10) are decoded by the
// loader's fallback with that same C++ library: for them the comparison with
// the written values (lossy tolerance) is the independent check, the exact
// one pins the fallback's part, channels and data-window placement.
//
// Usage: test_exr [scratch-dir]   (default: AE_TEST_EXR_DIR, under the build tree)

#include <adaptenv/envmap.h>
#include <adaptenv/exr.h>
#include <adaptenv/status.h>

#include <ImfChannelList.h>
#include <ImfCompression.h>
#include <ImfDeepFrameBuffer.h>
#include <ImfDeepScanLineOutputFile.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfInputPart.h>
#include <ImfLineOrder.h>
#include <ImfMultiPartInputFile.h>
#include <ImfMultiPartOutputFile.h>
#include <ImfOutputFile.h>
#include <ImfOutputPart.h>
#include <ImfPartType.h>
#include <ImfRgbaFile.h>
#include <ImfTileDescription.h>
#include <ImfTiledOutputFile.h>
#include <ImfThreading.h>
#include <ImfTiledOutputPart.h>
#include <OpenEXRConfig.h>
#include <half.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#ifndef AE_TEST_EXR_DIR
#define AE_TEST_EXR_DIR "test_exr_files"
#endif

namespace {

int g_pass = 0, g_fail = 0;
std::string g_dir;

// OpenEXRCore decodes DWAA/DWAB from 3.1.10 on (the C++ library and the Core
// come from the same package, so its version is the Core's). Before that the
// loader decodes DWA parts with the OpenEXR C++ library; either way they load.
const bool kCoreHasDwa =
    OPENEXR_VERSION_MAJOR * 10000 + OPENEXR_VERSION_MINOR * 100 + OPENEXR_VERSION_PATCH >= 30110;

bool is_dwa(Imf::Compression c) {
  return c == Imf::DWAA_COMPRESSION || c == Imf::DWAB_COMPRESSION;
}

#define CHECK(cond, ...)                                                   \
  do {                                                                     \
    if (cond) {                                                            \
      ++g_pass;                                                            \
    } else {                                                               \
      ++g_fail;                                                            \
      std::fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__);            \
      std::fprintf(stderr, __VA_ARGS__);                                   \
      std::fprintf(stderr, "  [last error: %s]\n", ae_last_error_message()); \
    }                                                                      \
  } while (0)

using Imath::half;
namespace I = Imf;

// The map is W x H pixels; the data window starts away from the origin (and
// at negative x) so that data-window offsets are exercised.
const int W = 80, H = 70, OX = -7, OY = 11;

Imath::Box2i window(int w, int h, int ox, int oy) {
  return Imath::Box2i(Imath::V2i(ox, oy), Imath::V2i(ox + w - 1, oy + h - 1));
}

// Smooth enough for the lossy codecs, yet neighbouring pixels differ by far
// more than any tolerance below, so a shifted pixel fails the exact checks.
float pattern(int x, int y, int c) {
  double v = 0.6 + 0.45 * std::sin(0.37 * x + 0.23 * y + 1.7 * c) + 0.011 * x + 0.013 * y +
             0.25 * c;
  return (float)v;
}

struct Plane {
  std::string name;
  I::PixelType type;
  std::vector<float> f;  // what is written, as float (for half: already rounded)
  std::vector<half> h;
  std::vector<uint32_t> u;
};

// Planes of a w x h image; value(x, y, channel) gives the value to store.
template <class F>
std::vector<Plane> make_planes(const std::vector<std::string> &names, I::PixelType type, int w,
                               int h, F value) {
  std::vector<Plane> planes;
  for (size_t c = 0; c < names.size(); ++c) {
    Plane p;
    p.name = names[c];
    p.type = type;
    p.f.resize((size_t)w * h);
    if (type == I::HALF) p.h.resize((size_t)w * h);
    if (type == I::UINT) p.u.resize((size_t)w * h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        size_t i = (size_t)y * w + x;
        float v = value(x, y, (int)c);
        if (type == I::HALF) {
          p.h[i] = half(v);
          v = (float)p.h[i];
        } else if (type == I::UINT) {
          p.u[i] = (uint32_t)std::fabs(v * 100.0f);
          v = (float)p.u[i];
        }
        p.f[i] = v;
      }
    planes.push_back(p);
  }
  return planes;
}

I::FrameBuffer frame_buffer(std::vector<Plane> &planes, const Imath::Box2i &dw) {
  I::FrameBuffer fb;
  int w = dw.max.x - dw.min.x + 1;
  for (Plane &p : planes) {
    if (p.type == I::HALF)
      fb.insert(p.name, I::Slice::Make(I::HALF, p.h.data(), dw, sizeof(half), sizeof(half) * w));
    else if (p.type == I::FLOAT)
      fb.insert(p.name, I::Slice::Make(I::FLOAT, p.f.data(), dw, sizeof(float), sizeof(float) * w));
    else
      fb.insert(p.name,
                I::Slice::Make(I::UINT, p.u.data(), dw, sizeof(uint32_t), sizeof(uint32_t) * w));
  }
  return fb;
}

struct WriteSpec {
  I::Compression compression = I::NO_COMPRESSION;
  bool tiled = false;
  I::LevelMode levels = I::ONE_LEVEL;
  I::LineOrder order = I::INCREASING_Y;
  int w = W, h = H, ox = OX, oy = OY;
};

void write_file(const std::string &path, const WriteSpec &s, std::vector<Plane> &planes) {
  Imath::Box2i dw = window(s.w, s.h, s.ox, s.oy);
  I::Header hdr(dw, dw);
  hdr.compression() = s.compression;
  hdr.lineOrder() = s.order;
  for (const Plane &p : planes) hdr.channels().insert(p.name, I::Channel(p.type));
  if (!s.tiled) {
    I::OutputFile out(path.c_str(), hdr);
    out.setFrameBuffer(frame_buffer(planes, dw));
    out.writePixels(s.h);
    return;
  }
  hdr.setTileDescription(I::TileDescription(16, 8, s.levels));
  I::TiledOutputFile out(path.c_str(), hdr);
  out.setFrameBuffer(frame_buffer(planes, dw));
  out.writeTiles(0, out.numXTiles(0) - 1, 0, out.numYTiles(0) - 1, 0);
  // Coarser mip levels get a constant, so that reading one by mistake shows.
  for (int l = 1; l < out.numLevels(); ++l) {
    Imath::Box2i lw = out.dataWindowForLevel(l);
    int lw_w = lw.max.x - lw.min.x + 1, lw_h = lw.max.y - lw.min.y + 1;
    std::vector<std::string> names;
    for (const Plane &p : planes) names.push_back(p.name);
    std::vector<Plane> lp =
        make_planes(names, planes[0].type, lw_w, lw_h, [](int, int, int) { return 99.0f; });
    out.setFrameBuffer(frame_buffer(lp, lw));
    out.writeTiles(0, out.numXTiles(l) - 1, 0, out.numYTiles(l) - 1, l);
  }
}

// The image of part `part` as the C++ library decodes it (float RGB, or Y in
// all three). InputPart reads tiled parts too (level 0).
std::vector<float> read_reference(const std::string &path, const std::vector<std::string> &names,
                                  int part = 0) {
  I::MultiPartInputFile file(path.c_str());
  I::InputPart in(file, part);
  Imath::Box2i dw = in.header().dataWindow();
  int w = dw.max.x - dw.min.x + 1, h = dw.max.y - dw.min.y + 1;
  std::vector<std::vector<float>> planes(names.size(), std::vector<float>((size_t)w * h));
  I::FrameBuffer fb;
  for (size_t c = 0; c < names.size(); ++c)
    fb.insert(names[c],
              I::Slice::Make(I::FLOAT, planes[c].data(), dw, sizeof(float), sizeof(float) * w));
  in.setFrameBuffer(fb);
  in.readPixels(dw.min.y, dw.max.y);
  std::vector<float> rgb((size_t)w * h * 3);
  for (size_t i = 0; i < (size_t)w * h; ++i)
    for (int k = 0; k < 3; ++k) rgb[i * 3 + k] = planes[names.size() == 1 ? 0 : k][i];
  return rgb;
}

// What the loaded map holds at every pixel centre, through the public API.
bool sample_map(const ae_envmap *map, int w, int h, std::vector<float> &rgb) {
  rgb.assign((size_t)w * h * 3, 0.0f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float dir[3], c[3];
      if (ae_envmap_pixel_to_direction(map, x + 0.5, y + 0.5, dir) != AE_SUCCESS) return false;
      if (ae_envmap_eval(map, dir, c) != AE_SUCCESS) return false;
      for (int k = 0; k < 3; ++k) rgb[((size_t)y * w + x) * 3 + k] = c[k];
    }
  return true;
}

std::vector<std::string> g_created;  // removed at the end if everything passed

std::string path_for(const std::string &name) {
  std::string p = g_dir + "/" + name;
  g_created.push_back(p);
  return p;
}

bool message_ok(const std::string &must_contain) {
  const char *m = ae_last_error_message();
  return m && m[0] != '\0' && (must_contain.empty() || std::strstr(m, must_contain.c_str()));
}

// A handle value the loader must overwrite with NULL on failure.
ae_envmap *sentinel() {
  static char dummy;
  return reinterpret_cast<ae_envmap *>(&dummy);
}

// Everything written to file descriptor 2 while it lives goes to a scratch
// file instead; bytes() says how much. The loader must never print (OpenEXR's
// C++ library included).
class StderrCapture {
 public:
  StderrCapture() {
    std::fflush(stderr);
    path_ = g_dir + "/stderr_capture.txt";
    int fd = open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    saved_ = dup(2);
    if (fd >= 0 && saved_ >= 0) {
      dup2(fd, 2);
      active_ = true;
    }
    if (fd >= 0) close(fd);
  }
  ~StderrCapture() { restore(); }
  // Restores stderr; returns the number of bytes captured (-1: no capture).
  long bytes() {
    restore();
    struct stat sb;
    if (!captured_ || stat(path_.c_str(), &sb) != 0) return -1;
    return (long)sb.st_size;
  }
  std::string text() {
    bytes();
    std::ifstream f(path_);
    return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  }

 private:
  void restore() {
    if (active_) {
      std::fflush(stderr);
      dup2(saved_, 2);
      active_ = false;
      captured_ = true;
    }
    if (saved_ >= 0) {
      close(saved_);
      saved_ = -1;
    }
  }
  std::string path_;
  int saved_ = -1;
  bool active_ = false, captured_ = false;
};

// Loads `path` expecting failure with `want` (or `alt`, if not AE_SUCCESS).
void expect_failure(const std::string &path, ae_status want, const char *what,
                    ae_status alt = AE_SUCCESS, const ae_envmap_options *opt = nullptr) {
  ae_envmap *map = sentinel();
  ae_status st = ae_envmap_load_exr(path.c_str(), opt, &map);
  bool ok = st == want || (alt != AE_SUCCESS && st == alt);
  CHECK(ok, "%s: got %s, want %s", what, ae_status_string(st), ae_status_string(want));
  CHECK(map == nullptr, "%s: out_map not set to NULL on failure", what);
  std::string base = path.substr(path.find_last_of('/') + 1);
  CHECK(message_ok(base), "%s: message empty or lacks the file name", what);
  if (st == AE_SUCCESS && map != sentinel()) ae_envmap_release(map);
}

std::vector<unsigned char> read_bytes(const std::string &path) {
  std::ifstream f(path, std::ios::binary);
  return std::vector<unsigned char>((std::istreambuf_iterator<char>(f)),
                                    std::istreambuf_iterator<char>());
}

void write_bytes(const std::string &path, const unsigned char *data, size_t n) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char *>(data), (std::streamsize)n);
}

// End of the (single-part) header: the offset table starts there.
size_t header_end(const std::vector<unsigned char> &b) {
  size_t p = 8;
  while (p < b.size()) {
    if (b[p] == 0) return p + 1;
    while (p < b.size() && b[p]) ++p;  // name
    ++p;
    while (p < b.size() && b[p]) ++p;  // type
    ++p;
    if (p + 4 > b.size()) break;
    int32_t size;
    std::memcpy(&size, &b[p], 4);
    p += 4 + (size_t)size;
  }
  return b.size();
}

const char *comp_name(I::Compression c) {
  static const char *names[] = {"NONE", "RLE",   "ZIPS", "ZIP",  "PIZ",
                                "PXR24", "B44", "B44A", "DWAA", "DWAB"};
  return (int)c >= 0 && (int)c < 10 ? names[(int)c] : "?";
}

// ---- every compression x type x channel layout x storage -------------------

struct Layout {
  const char *name;
  std::vector<std::string> channels;
  uint32_t kept;  // channels the map keeps
};

void test_matrix() {
  const I::Compression comps[] = {
      I::NO_COMPRESSION,   I::RLE_COMPRESSION,  I::ZIPS_COMPRESSION, I::ZIP_COMPRESSION,
      I::PIZ_COMPRESSION,  I::PXR24_COMPRESSION, I::B44_COMPRESSION,  I::B44A_COMPRESSION,
      I::DWAA_COMPRESSION, I::DWAB_COMPRESSION};
  const Layout layouts[] = {{"rgb", {"B", "G", "R"}, 3},
                            {"rgba", {"A", "B", "G", "R"}, 3},
                            {"y", {"Y"}, 1}};
  // Largest error seen per compression and type, for the report.
  double worst[10][2] = {{0}};
  int loaded[10][2] = {{0}};
  int cases = 0, exact_cases = 0, dwa_loaded = 0;

  for (I::Compression comp : comps) {
    for (int t = 0; t < 2; ++t) {
      I::PixelType type = t ? I::FLOAT : I::HALF;
      // Which combinations store the values untouched: PXR24 keeps half
      // exactly (it only shortens float), B44 stores float channels as is.
      bool lossless = comp == I::NO_COMPRESSION || comp == I::RLE_COMPRESSION ||
                      comp == I::ZIPS_COMPRESSION || comp == I::ZIP_COMPRESSION ||
                      comp == I::PIZ_COMPRESSION ||
                      (comp == I::PXR24_COMPRESSION && type == I::HALF) ||
                      ((comp == I::B44_COMPRESSION || comp == I::B44A_COMPRESSION) &&
                       type == I::FLOAT);
      for (const Layout &lay : layouts) {
        for (int tiled = 0; tiled < 2; ++tiled) {
          char name[96];
          std::snprintf(name, sizeof name, "m_%s_%s_%s_%s.exr", comp_name(comp),
                        t ? "float" : "half", lay.name, tiled ? "tiled" : "scan");
          std::string path = path_for(name);
          WriteSpec spec;
          spec.compression = comp;
          spec.tiled = tiled != 0;
          // Alphabetical channel order in the file is B, G, R; the names here
          // map each plane to its pattern channel (R = 0, G = 1, B = 2).
          auto value = [&](int x, int y, int c) {
            const std::string &n = lay.channels[(size_t)c];
            int k = n == "R" ? 0 : n == "G" ? 1 : n == "B" ? 2 : n == "Y" ? 0 : 3;
            return k == 3 ? 0.5f : pattern(x, y, k);
          };
          std::vector<Plane> planes = make_planes(lay.channels, type, W, H, value);
          try {
            write_file(path, spec, planes);
          } catch (const std::exception &e) {
            CHECK(false, "%s: writing failed: %s", name, e.what());
            continue;
          }
          ++cases;
          const int failures_before = g_fail;
          ae_envmap *map = sentinel();
          ae_status st;
          {
            StderrCapture quiet;
            st = ae_envmap_load_exr(path.c_str(), nullptr, &map);
            long printed = quiet.bytes();
            CHECK(printed == 0, "%s: the load wrote %ld bytes to stderr", name, printed);
          }
          // Every compression must load, DWAA/DWAB included (through the C++
          // fallback when the Core predates DWA).
          CHECK(st == AE_SUCCESS, "%s: load returned %s", name, ae_status_string(st));
          if (st != AE_SUCCESS) continue;
          if (is_dwa(comp)) ++dwa_loaded;
          ae_envmap_info info;
          std::memset(&info, 0, sizeof info);
          CHECK(ae_envmap_get_info(map, &info) == AE_SUCCESS && info.width == (uint32_t)W &&
                    info.height == (uint32_t)H && info.channels == lay.kept,
                "%s: info %ux%u x%u, want %dx%d x%u", name, info.width, info.height,
                info.channels, W, H, lay.kept);
          std::vector<float> got;
          bool sampled = sample_map(map, W, H, got);
          CHECK(sampled, "%s: sampling the map failed", name);
          ae_envmap_release(map);
          if (!sampled) continue;

          // What was written, as RGB.
          std::vector<float> written((size_t)W * H * 3);
          for (size_t i = 0; i < (size_t)W * H; ++i)
            for (int k = 0; k < 3; ++k) {
              const char *want = lay.kept == 1 ? "Y" : k == 0 ? "R" : k == 1 ? "G" : "B";
              for (const Plane &p : planes)
                if (p.name == want) written[i * 3 + k] = p.f[i];
            }
          std::vector<std::string> ref_names = {"R", "G", "B"};
          if (lay.kept == 1) ref_names = {"Y"};
          std::vector<float> ref = read_reference(path, ref_names);
          size_t bad_ref = 0, bad_written = 0, first_bad = (size_t)-1;
          double max_err = 0.0;
          for (size_t i = 0; i < got.size(); ++i) {
            if (got[i] != ref[i]) {
              ++bad_ref;
              if (first_bad == (size_t)-1) first_bad = i;
            }
            double e = std::fabs((double)got[i] - written[i]);
            double rel = e / std::max(1e-3, std::fabs((double)written[i]));
            if (rel > max_err) max_err = rel;
            // Tolerance for the lossy cases: 3% relative. Measured worst cases
            // are printed below; the exact comparison against the C++ decoder
            // is what pins each pixel to its place.
            if (lossless ? got[i] != written[i] : rel > 0.03) ++bad_written;
          }
          worst[(int)comp][t] = std::max(worst[(int)comp][t], max_err);
          ++loaded[(int)comp][t];
          if (lossless) ++exact_cases;
          CHECK(bad_ref == 0,
                "%s: %zu values differ from the C++ decoder "
                "(first: pixel %zu ch %zu got %g, ref %g)",
                name, bad_ref, first_bad / 3, first_bad % 3,
                first_bad == (size_t)-1 ? 0.0 : got[first_bad],
                first_bad == (size_t)-1 ? 0.0 : ref[first_bad]);
          CHECK(bad_written == 0, "%s: %zu values %s (max rel err %.3g)", name, bad_written,
                lossless ? "are not exact" : "exceed the 3%% tolerance", max_err);
          if (g_fail == failures_before) std::remove(path.c_str());  // kept for a look otherwise
        }
      }
    }
  }
  std::printf("matrix: %d files (%d compared exactly with the written values)\n", cases,
              exact_cases);
  CHECK(dwa_loaded == 24, "%d of 24 DWAA/DWAB files loaded", dwa_loaded);
  std::printf("%d DWAA/DWAB files loaded (%s)\n", dwa_loaded,
              kCoreHasDwa ? "OpenEXRCore " OPENEXR_VERSION_STRING " decodes DWA"
                          : "OpenEXRCore " OPENEXR_VERSION_STRING
                            " predates DWA decoding (3.1.10): OpenEXR C++ fallback");
  std::printf("worst relative error vs written values, half / float (files loaded of 6):\n");
  for (int c = 0; c < 10; ++c)
    std::printf("  %-6s %-8.3g (%d) / %-8.3g (%d)\n", comp_name((I::Compression)c), worst[c][0],
                loaded[c][0], worst[c][1], loaded[c][1]);
}

// ---- other layouts the loader accepts --------------------------------------

// Loads `path` and compares every pixel centre with expect(x, y, k).
template <class F>
void expect_image(const std::string &path, int w, int h, uint32_t channels, F expect,
                  const char *what) {
  ae_envmap *map = nullptr;
  ae_status st = ae_envmap_load_exr(path.c_str(), nullptr, &map);
  CHECK(st == AE_SUCCESS, "%s: load returned %s", what, ae_status_string(st));
  if (st != AE_SUCCESS) return;
  ae_envmap_info info;
  std::memset(&info, 0, sizeof info);
  ae_envmap_get_info(map, &info);
  CHECK(info.width == (uint32_t)w && info.height == (uint32_t)h && info.channels == channels,
        "%s: info %ux%u x%u", what, info.width, info.height, info.channels);
  std::vector<float> got;
  bool ok = sample_map(map, w, h, got);
  size_t bad = 0;
  for (int y = 0; ok && y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < 3; ++k)
        if (got[((size_t)y * w + x) * 3 + k] != expect(x, y, k)) ++bad;
  CHECK(ok && bad == 0, "%s: %zu values differ", what, bad);
  ae_envmap_release(map);
}

float half_pattern(int x, int y, int k) { return (float)half(pattern(x, y, k)); }

void test_layouts() {
  std::vector<std::string> rgb = {"R", "G", "B"};
  // The first three planes get the pattern, any others a constant 50.
  auto rgb_then_50 = [](int x, int y, int c) { return c < 3 ? pattern(x, y, c) : 50.0f; };
  {  // mip-mapped tiles: level 0 only
    WriteSpec s;
    s.tiled = true;
    s.levels = I::MIPMAP_LEVELS;
    s.compression = I::ZIP_COMPRESSION;
    std::vector<Plane> p = make_planes(rgb, I::HALF, W, H, pattern);
    write_file(path_for("mipmap.exr"), s, p);
    expect_image(path_for("mipmap.exr"), W, H, 3, half_pattern, "mipmapped tiled file");
  }
  {  // rip-mapped tiles: level (0, 0)
    WriteSpec s;
    s.tiled = true;
    s.levels = I::RIPMAP_LEVELS;
    s.compression = I::PIZ_COMPRESSION;
    Imath::Box2i dw = window(s.w, s.h, s.ox, s.oy);
    I::Header hdr(dw, dw);
    hdr.compression() = s.compression;
    for (auto &n : rgb) hdr.channels().insert(n, I::Channel(I::HALF));
    hdr.setTileDescription(I::TileDescription(16, 8, I::RIPMAP_LEVELS));
    std::vector<Plane> p = make_planes(rgb, I::HALF, W, H, pattern);
    {
      I::TiledOutputFile out(path_for("ripmap.exr").c_str(), hdr);
      for (int ly = 0; ly < out.numYLevels(); ++ly)
        for (int lx = 0; lx < out.numXLevels(); ++lx) {
          Imath::Box2i lw = out.dataWindowForLevel(lx, ly);
          int a = lw.max.x - lw.min.x + 1, b = lw.max.y - lw.min.y + 1;
          auto seven = [](int, int, int) { return 7.0f; };
          std::vector<Plane> lp = lx == 0 && ly == 0 ? p : make_planes(rgb, I::HALF, a, b, seven);
          out.setFrameBuffer(frame_buffer(lp, lw));
          out.writeTiles(0, out.numXTiles(lx) - 1, 0, out.numYTiles(ly) - 1, lx, ly);
        }
    }
    expect_image(path_for("ripmap.exr"), W, H, 3, half_pattern, "ripmapped tiled file");
  }
  {  // decreasing line order
    WriteSpec s;
    s.order = I::DECREASING_Y;
    s.compression = I::ZIP_COMPRESSION;
    std::vector<Plane> p = make_planes(rgb, I::FLOAT, W, H, pattern);
    write_file(path_for("decreasing.exr"), s, p);
    expect_image(path_for("decreasing.exr"), W, H, 3, pattern, "DECREASING_Y scanlines");
  }
  {  // mixed channel types: R half, G float, B half
    Imath::Box2i dw = window(W, H, OX, OY);
    I::Header hdr(dw, dw);
    hdr.compression() = I::PIZ_COMPRESSION;
    auto red = [](int x, int y, int) { return pattern(x, y, 0); };
    auto green = [](int x, int y, int) { return pattern(x, y, 1); };
    auto blue = [](int x, int y, int) { return pattern(x, y, 2); };
    std::vector<Plane> r = make_planes({"R"}, I::HALF, W, H, red);
    std::vector<Plane> g = make_planes({"G"}, I::FLOAT, W, H, green);
    std::vector<Plane> b = make_planes({"B"}, I::HALF, W, H, blue);
    std::vector<Plane> all = {r[0], g[0], b[0]};
    for (const Plane &q : all) hdr.channels().insert(q.name, I::Channel(q.type));
    {
      I::OutputFile out(path_for("mixed.exr").c_str(), hdr);
      out.setFrameBuffer(frame_buffer(all, dw));
      out.writePixels(H);
    }
    expect_image(path_for("mixed.exr"), W, H, 3,
                 [](int x, int y, int k) {
                   return k == 1 ? pattern(x, y, 1) : half_pattern(x, y, k);
                 },
                 "mixed half/float channels");
  }
  {  // a layer prefix when there is no unprefixed set
    WriteSpec s;
    s.compression = I::ZIPS_COMPRESSION;
    std::vector<Plane> p =
        make_planes({"sky.R", "sky.G", "sky.B", "sky.A"}, I::FLOAT, W, H, pattern);
    write_file(path_for("layer.exr"), s, p);
    expect_image(path_for("layer.exr"), W, H, 3, pattern, "layer-prefixed RGB");
  }
  {  // nested layer prefix, Y only
    WriteSpec s;
    std::vector<Plane> p = make_planes({"env.lum.Y"}, I::HALF, W, H, pattern);
    write_file(path_for("layer_y.exr"), s, p);
    expect_image(path_for("layer_y.exr"), W, H, 1,
                 [](int x, int y, int) { return half_pattern(x, y, 0); }, "layer-prefixed Y");
  }
  {  // unprefixed RGB wins over a layer
    WriteSpec s;
    std::vector<Plane> p = make_planes({"R", "G", "B", "a.R", "a.G", "a.B"}, I::FLOAT, W, H,
                                       rgb_then_50);
    write_file(path_for("layer_and_plain.exr"), s, p);
    expect_image(path_for("layer_and_plain.exr"), W, H, 3, pattern, "unprefixed RGB preferred");
  }
  {  // RGB wins over Y in the same file
    WriteSpec s;
    std::vector<Plane> p = make_planes({"R", "G", "B", "Y"}, I::FLOAT, W, H,
                                       rgb_then_50);
    write_file(path_for("rgb_and_y.exr"), s, p);
    expect_image(path_for("rgb_and_y.exr"), W, H, 3, pattern, "RGB preferred over Y");
  }
  {  // multi-part: part 0 holds only depth, part 1 the colours
    Imath::Box2i dw = window(W, H, OX, OY);
    I::Header h0(dw, dw), h1(dw, dw);
    h0.setName("depth");
    h0.setType(I::SCANLINEIMAGE);
    h0.channels().insert("Z", I::Channel(I::FLOAT));
    h1.setName("beauty");
    h1.setType(I::TILEDIMAGE);
    h1.setTileDescription(I::TileDescription(32, 16));
    h1.compression() = I::ZIP_COMPRESSION;
    for (auto &n : rgb) h1.channels().insert(n, I::Channel(I::HALF));
    std::vector<I::Header> headers = {h0, h1};
    std::vector<Plane> z = make_planes({"Z"}, I::FLOAT, W, H, [](int, int, int) { return 3.0f; });
    std::vector<Plane> c = make_planes(rgb, I::HALF, W, H, pattern);
    {
      I::MultiPartOutputFile mp(path_for("multipart.exr").c_str(), headers.data(), 2);
      I::OutputPart p0(mp, 0);
      p0.setFrameBuffer(frame_buffer(z, dw));
      p0.writePixels(H);
      I::TiledOutputPart p1(mp, 1);
      p1.setFrameBuffer(frame_buffer(c, dw));
      p1.writeTiles(0, p1.numXTiles() - 1, 0, p1.numYTiles() - 1);
    }
    expect_image(path_for("multipart.exr"), W, H, 3, half_pattern, "multi-part, RGB in part 1");
  }
}

// ---- DWA: the layouts again, through the C++ fallback -------------------------

// The written values of the planes named `want` (R, G, B, or one Y), as RGB.
std::vector<float> written_rgb(const std::vector<Plane> &planes,
                               const std::vector<std::string> &want, int w, int h) {
  std::vector<float> rgb((size_t)w * h * 3, -1.0f);
  for (size_t i = 0; i < (size_t)w * h; ++i)
    for (int k = 0; k < 3; ++k)
      for (const Plane &p : planes)
        if (p.name == want[want.size() == 1 ? 0 : (size_t)k]) rgb[i * 3 + k] = p.f[i];
  return rgb;
}

// Loads a lossy file; every value must equal what the C++ library decodes
// from part `part`, channels `ref_names`, and be within 3% of `written`.
// Returns the loaded values (empty on failure).
std::vector<float> expect_lossy(const std::string &path, int part,
                                const std::vector<std::string> &ref_names, int w, int h,
                                const std::vector<float> &written, const char *what) {
  ae_envmap *map = nullptr;
  ae_status st = ae_envmap_load_exr(path.c_str(), nullptr, &map);
  CHECK(st == AE_SUCCESS, "%s: load returned %s", what, ae_status_string(st));
  if (st != AE_SUCCESS) return {};
  ae_envmap_info info;
  std::memset(&info, 0, sizeof info);
  ae_envmap_get_info(map, &info);
  uint32_t kept = ref_names.size() == 1 ? 1u : 3u;
  CHECK(info.width == (uint32_t)w && info.height == (uint32_t)h && info.channels == kept,
        "%s: info %ux%u x%u", what, info.width, info.height, info.channels);
  std::vector<float> got;
  bool ok = sample_map(map, w, h, got);
  ae_envmap_release(map);
  CHECK(ok, "%s: sampling failed", what);
  if (!ok) return {};
  std::vector<float> ref = read_reference(path, ref_names, part);
  size_t bad_ref = 0, bad_written = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    if (got[i] != ref[i]) ++bad_ref;
    double rel = std::fabs((double)got[i] - written[i]) /
                 std::max(1e-3, std::fabs((double)written[i]));
    if (!(rel <= 0.03)) ++bad_written;
  }
  CHECK(bad_ref == 0, "%s: %zu values differ from the C++ decoder", what, bad_ref);
  CHECK(bad_written == 0, "%s: %zu values exceed the 3%% tolerance", what, bad_written);
  return got;
}

void test_dwa_layouts() {
  std::vector<std::string> rgb = {"R", "G", "B"};
  {  // a larger scanline file: several DWAB chunks (256 lines each)
    WriteSpec s;
    s.compression = I::DWAB_COMPRESSION;
    s.w = 300;
    s.h = 600;
    std::vector<Plane> p = make_planes({"A", "B", "G", "R"}, I::HALF, s.w, s.h, pattern);
    write_file(path_for("dwab_large.exr"), s, p);
    expect_lossy(path_for("dwab_large.exr"), 0, rgb, s.w, s.h, written_rgb(p, rgb, s.w, s.h),
                 "DWAB 300x600, 3 chunks");
  }
  {  // mip-mapped tiles: level 0 only (the other levels hold 99)
    WriteSpec s;
    s.tiled = true;
    s.levels = I::MIPMAP_LEVELS;
    s.compression = I::DWAB_COMPRESSION;
    std::vector<Plane> p = make_planes(rgb, I::HALF, W, H, pattern);
    write_file(path_for("dwab_mipmap.exr"), s, p);
    expect_lossy(path_for("dwab_mipmap.exr"), 0, rgb, W, H, written_rgb(p, rgb, W, H),
                 "DWAB mip-mapped tiles");
  }
  {  // decreasing line order
    WriteSpec s;
    s.order = I::DECREASING_Y;
    s.compression = I::DWAA_COMPRESSION;
    std::vector<Plane> p = make_planes(rgb, I::FLOAT, W, H, pattern);
    write_file(path_for("dwaa_decreasing.exr"), s, p);
    expect_lossy(path_for("dwaa_decreasing.exr"), 0, rgb, W, H, written_rgb(p, rgb, W, H),
                 "DWAA DECREASING_Y scanlines");
  }
  {  // a layer prefix; the unprefixed Z and the layer's A are not read
    WriteSpec s;
    s.compression = I::DWAB_COMPRESSION;
    std::vector<std::string> names = {"sky.R", "sky.G", "sky.B", "sky.A", "Z"};
    std::vector<Plane> p = make_planes(names, I::FLOAT, W, H, pattern);
    write_file(path_for("dwab_layer.exr"), s, p);
    std::vector<std::string> want = {"sky.R", "sky.G", "sky.B"};
    expect_lossy(path_for("dwab_layer.exr"), 0, want, W, H, written_rgb(p, want, W, H),
                 "DWAB layer-prefixed RGB");
  }
  {  // nested layer prefix, Y only, tiled
    WriteSpec s;
    s.tiled = true;
    s.compression = I::DWAB_COMPRESSION;
    std::vector<Plane> p = make_planes({"env.lum.Y"}, I::HALF, W, H, pattern);
    write_file(path_for("dwab_layer_y.exr"), s, p);
    expect_lossy(path_for("dwab_layer_y.exr"), 0, {"env.lum.Y"}, W, H,
                 written_rgb(p, {"env.lum.Y"}, W, H), "DWAB layer-prefixed Y, tiled");
  }
  // Multi-part: part 0 holds only depth, part 1 (scanline or tiled) the
  // colours; part 2 other colours that must not be read.
  for (int tiled = 0; tiled < 2; ++tiled) {
    Imath::Box2i dw = window(W, H, OX, OY);
    I::Header h0(dw, dw), h1(dw, dw), h2(dw, dw);
    h0.setName("depth");
    h0.setType(I::SCANLINEIMAGE);
    h0.channels().insert("Z", I::Channel(I::FLOAT));
    h1.setName("beauty");
    h1.setType(tiled ? I::TILEDIMAGE : I::SCANLINEIMAGE);
    if (tiled) h1.setTileDescription(I::TileDescription(32, 16));
    h1.compression() = tiled ? I::DWAB_COMPRESSION : I::DWAA_COMPRESSION;
    for (auto &n : rgb) h1.channels().insert(n, I::Channel(I::HALF));
    h2.setName("other");
    h2.setType(I::SCANLINEIMAGE);
    h2.compression() = I::DWAB_COMPRESSION;
    for (auto &n : rgb) h2.channels().insert(n, I::Channel(I::HALF));
    std::vector<I::Header> headers = {h0, h1, h2};
    std::vector<Plane> z = make_planes({"Z"}, I::FLOAT, W, H, [](int, int, int) { return 3.0f; });
    std::vector<Plane> c = make_planes(rgb, I::HALF, W, H, pattern);
    std::vector<Plane> o = make_planes(rgb, I::HALF, W, H, [](int, int, int) { return 40.0f; });
    const char *name = tiled ? "dwa_multipart_tiled.exr" : "dwa_multipart_scan.exr";
    {
      I::MultiPartOutputFile mp(path_for(name).c_str(), headers.data(), 3);
      I::OutputPart p0(mp, 0);
      p0.setFrameBuffer(frame_buffer(z, dw));
      p0.writePixels(H);
      if (tiled) {
        I::TiledOutputPart p1(mp, 1);
        p1.setFrameBuffer(frame_buffer(c, dw));
        p1.writeTiles(0, p1.numXTiles() - 1, 0, p1.numYTiles() - 1);
      } else {
        I::OutputPart p1(mp, 1);
        p1.setFrameBuffer(frame_buffer(c, dw));
        p1.writePixels(H);
      }
      I::OutputPart p2(mp, 2);
      p2.setFrameBuffer(frame_buffer(o, dw));
      p2.writePixels(H);
    }
    expect_lossy(path_for(name), 1, rgb, W, H, written_rgb(c, rgb, W, H),
                 tiled ? "DWAB multi-part, tiled RGB in part 1"
                       : "DWAA multi-part, scanline RGB in part 1");
  }
  {  // OpenEXR's global thread pool: the application's setting is used and
     // left alone; the result is the same with worker threads, and with
     // several loads at once.
    WriteSpec s;
    s.compression = I::DWAB_COMPRESSION;
    s.w = 300;
    s.h = 600;
    std::vector<Plane> p = make_planes(rgb, I::FLOAT, s.w, s.h, pattern);
    std::string path = path_for("dwab_threads.exr");
    write_file(path, s, p);
    std::vector<float> written = written_rgb(p, rgb, s.w, s.h);
    const int before = I::globalThreadCount();
    std::vector<float> serial = expect_lossy(path, 0, rgb, s.w, s.h, written, "DWAB, no workers");
    CHECK(I::globalThreadCount() == before, "the load changed the global thread count %d -> %d",
          before, I::globalThreadCount());
    I::setGlobalThreadCount(3);
    std::vector<float> pooled = expect_lossy(path, 0, rgb, s.w, s.h, written, "DWAB, 3 workers");
    CHECK(I::globalThreadCount() == 3, "the load changed the global thread count 3 -> %d",
          I::globalThreadCount());
    CHECK(!serial.empty() && pooled == serial, "DWAB: different values with worker threads");
    // Concurrent loads (the pool still has 3 threads).
    const int kThreads = 4;
    std::vector<std::vector<float>> results(kThreads);
    std::vector<ae_status> status(kThreads, AE_ERROR_IO);
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t)
      threads.emplace_back([&, t]() {
        ae_envmap *map = nullptr;
        status[(size_t)t] = ae_envmap_load_exr(path.c_str(), nullptr, &map);
        if (status[(size_t)t] == AE_SUCCESS) {
          sample_map(map, s.w, s.h, results[(size_t)t]);
          ae_envmap_release(map);
        }
      });
    for (std::thread &th : threads) th.join();
    I::setGlobalThreadCount(before);
    for (int t = 0; t < kThreads; ++t)
      CHECK(status[(size_t)t] == AE_SUCCESS && results[(size_t)t] == serial,
            "concurrent DWAB load %d: %s, %s values", t, ae_status_string(status[(size_t)t]),
            results[(size_t)t] == serial ? "same" : "different");
  }
}

// ---- pixel policies ---------------------------------------------------------

void test_pixel_policies() {
  std::vector<std::string> rgb = {"R", "G", "B"};
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  {  // negative values are clamped to 0 and counted
    std::vector<Plane> p = make_planes(rgb, I::FLOAT, W, H, [](int x, int y, int c) {
      return (x + y) % 7 == 0 ? -pattern(x, y, c) : pattern(x, y, c);
    });
    uint64_t negatives = 0;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x)
        if ((x + y) % 7 == 0) negatives += 3;
    WriteSpec s;
    s.compression = I::ZIP_COMPRESSION;
    write_file(path_for("negative.exr"), s, p);
    expect_image(path_for("negative.exr"), W, H, 3,
                 [](int x, int y, int k) { return (x + y) % 7 == 0 ? 0.0f : pattern(x, y, k); },
                 "negative pixels clamped to 0");
    ae_envmap *map = nullptr;
    if (ae_envmap_load_exr(path_for("negative.exr").c_str(), nullptr, &map) == AE_SUCCESS) {
      ae_envmap_info info;
      ae_envmap_get_info(map, &info);
      CHECK(info.negative_clamped == negatives, "negative_clamped = %llu, want %llu",
            (unsigned long long)info.negative_clamped, (unsigned long long)negatives);
      ae_envmap_release(map);
    }
  }
  {  // NaN and Inf: refused by default, zeroed on request (half file)
    std::vector<Plane> p = make_planes(rgb, I::HALF, W, H, pattern);
    p[0].h[(size_t)5 * W + 9] = half(nan);   // R at (9, 5)
    p[2].h[(size_t)40 * W + 70] = half(inf);  // B at (70, 40)
    p[0].f[(size_t)5 * W + 9] = 0.0f;
    p[2].f[(size_t)40 * W + 70] = 0.0f;
    WriteSpec s;
    s.compression = I::PIZ_COMPRESSION;
    write_file(path_for("nonfinite.exr"), s, p);
    expect_failure(path_for("nonfinite.exr"), AE_ERROR_INVALID_PIXEL, "NaN refused by default");
    ae_envmap_options opt;
    ae_envmap_options_init(&opt);
    opt.nonfinite = AE_NONFINITE_ZERO;
    ae_envmap *map = nullptr;
    ae_status st = ae_envmap_load_exr(path_for("nonfinite.exr").c_str(), &opt, &map);
    CHECK(st == AE_SUCCESS, "AE_NONFINITE_ZERO: load returned %s", ae_status_string(st));
    if (st == AE_SUCCESS) {
      ae_envmap_info info;
      ae_envmap_get_info(map, &info);
      CHECK(info.nonfinite_zeroed == 2, "nonfinite_zeroed = %llu, want 2",
            (unsigned long long)info.nonfinite_zeroed);
      std::vector<float> got;
      bool ok = sample_map(map, W, H, got);
      size_t bad = 0;
      for (size_t i = 0; ok && i < (size_t)W * H; ++i)
        for (int k = 0; k < 3; ++k)
          if (got[i * 3 + k] != p[(size_t)k].f[i]) ++bad;
      CHECK(ok && bad == 0, "AE_NONFINITE_ZERO: %zu values differ", bad);
      ae_envmap_release(map);
    }
    // The same NaN in a float file.
    std::vector<Plane> q = make_planes(rgb, I::FLOAT, W, H, pattern);
    q[1].f[(size_t)H / 2 * W] = nan;
    write_file(path_for("nonfinite_float.exr"), s, q);
    expect_failure(path_for("nonfinite_float.exr"), AE_ERROR_INVALID_PIXEL, "float NaN refused");
  }
}

// ---- bad input ---------------------------------------------------------------

void test_bad_input() {
  std::vector<std::string> rgb = {"R", "G", "B"};
  {  // NULL arguments
    ae_envmap *map = sentinel();
    ae_status st = ae_envmap_load_exr(nullptr, nullptr, &map);
    CHECK(st == AE_ERROR_INVALID_ARGUMENT, "NULL path: got %s", ae_status_string(st));
    CHECK(map == nullptr, "NULL path: out_map not cleared");
    CHECK(message_ok(""), "NULL path: no message");
    st = ae_envmap_load_exr(path_for("whatever.exr").c_str(), nullptr, nullptr);
    CHECK(st == AE_ERROR_INVALID_ARGUMENT, "NULL out_map: got %s", ae_status_string(st));
    CHECK(message_ok(""), "NULL out_map: no message");
  }
  expect_failure(path_for("does_not_exist.exr"), AE_ERROR_IO, "missing file");
  {
    std::string d = path_for("a_directory.exr");
    mkdir(d.c_str(), 0755);
    expect_failure(d, AE_ERROR_IO, "directory", AE_ERROR_CORRUPT_DATA);
    rmdir(d.c_str());
  }
  {
    const char text[] = "This is not an OpenEXR file, just some text that was renamed.\n";
    write_bytes(path_for("text.exr"), (const unsigned char *)text, sizeof text - 1);
    expect_failure(path_for("text.exr"), AE_ERROR_CORRUPT_DATA, "text file named .exr");
    write_bytes(path_for("empty.exr"), nullptr, 0);
    expect_failure(path_for("empty.exr"), AE_ERROR_CORRUPT_DATA, "empty file");
  }
  {  // only a Z channel
    WriteSpec s;
    std::vector<Plane> p = make_planes({"Z"}, I::FLOAT, W, H, pattern);
    write_file(path_for("z_only.exr"), s, p);
    expect_failure(path_for("z_only.exr"), AE_ERROR_UNSUPPORTED, "Z channel only");
  }
  {  // incomplete RGB (no B) and nothing else usable
    WriteSpec s;
    std::vector<Plane> p = make_planes({"R", "G"}, I::HALF, W, H, pattern);
    write_file(path_for("rg_only.exr"), s, p);
    expect_failure(path_for("rg_only.exr"), AE_ERROR_UNSUPPORTED, "R and G without B");
  }
  {  // uint channels
    WriteSpec s;
    std::vector<Plane> p = make_planes(rgb, I::UINT, W, H, pattern);
    write_file(path_for("uint.exr"), s, p);
    expect_failure(path_for("uint.exr"), AE_ERROR_UNSUPPORTED, "uint channels");
  }
  {  // luminance/chroma with sub-sampled RY, BY
    std::vector<I::Rgba> px((size_t)64 * 32);
    for (int y = 0; y < 32; ++y)
      for (int x = 0; x < 64; ++x)
        px[(size_t)y * 64 + x] = I::Rgba(pattern(x, y, 0), pattern(x, y, 1), pattern(x, y, 2), 1);
    {
      I::RgbaOutputFile out(path_for("yc.exr").c_str(), 64, 32, I::WRITE_YC);
      out.setFrameBuffer(px.data(), 1, 64);
      out.writePixels(32);
    }
    expect_failure(path_for("yc.exr"), AE_ERROR_UNSUPPORTED, "Y/RY/BY image");
  }
  {  // R, G, B with B sub-sampled 2x2
    I::Header hdr(64, 32);
    hdr.channels().insert("R", I::Channel(I::HALF));
    hdr.channels().insert("G", I::Channel(I::HALF));
    hdr.channels().insert("B", I::Channel(I::HALF, 2, 2));
    std::vector<half> full((size_t)64 * 32, half(1.0f)), sub((size_t)32 * 16, half(2.0f));
    I::FrameBuffer fb;
    fb.insert("R", I::Slice(I::HALF, (char *)full.data(), sizeof(half), sizeof(half) * 64));
    fb.insert("G", I::Slice(I::HALF, (char *)full.data(), sizeof(half), sizeof(half) * 64));
    fb.insert("B", I::Slice(I::HALF, (char *)sub.data(), sizeof(half), sizeof(half) * 32, 2, 2));
    {
      I::OutputFile out(path_for("subsampled.exr").c_str(), hdr);
      out.setFrameBuffer(fb);
      out.writePixels(32);
    }
    expect_failure(path_for("subsampled.exr"), AE_ERROR_UNSUPPORTED, "sub-sampled B");
  }
  {  // deep scanline RGB
    const int w = 8, h = 4;
    I::Header hdr(w, h);
    hdr.setType(I::DEEPSCANLINE);
    hdr.compression() = I::ZIPS_COMPRESSION;
    for (auto &n : rgb) hdr.channels().insert(n, I::Channel(I::FLOAT));
    std::vector<unsigned> counts((size_t)w * h, 1);
    std::vector<float> samples((size_t)w * h * 3, 1.0f);
    std::vector<float *> ptrs[3];
    for (int c = 0; c < 3; ++c) {
      ptrs[c].resize((size_t)w * h);
      for (size_t i = 0; i < ptrs[c].size(); ++i) ptrs[c][i] = &samples[i * 3 + c];
    }
    {
      I::DeepScanLineOutputFile out(path_for("deep.exr").c_str(), hdr);
      I::DeepFrameBuffer fb;
      fb.insertSampleCountSlice(
          I::Slice(I::UINT, (char *)counts.data(), sizeof(unsigned), sizeof(unsigned) * w));
      for (int c = 0; c < 3; ++c)
        fb.insert(rgb[(size_t)c], I::DeepSlice(I::FLOAT, (char *)ptrs[c].data(), sizeof(float *),
                                               sizeof(float *) * w, sizeof(float) * 3));
      out.setFrameBuffer(fb);
      out.writePixels(h);
    }
    expect_failure(path_for("deep.exr"), AE_ERROR_UNSUPPORTED, "deep data");
  }
  {  // data windows beyond the limits, patched into a valid header
    WriteSpec s;
    s.w = 8;
    s.h = 4;
    s.ox = 0;
    s.oy = 0;
    std::vector<Plane> p = make_planes(rgb, I::HALF, 8, 4, pattern);
    write_file(path_for("small.exr"), s, p);
    std::vector<unsigned char> b = read_bytes(path_for("small.exr"));
    const char key[] = "dataWindow\0box2i";
    size_t at = 0;
    for (size_t i = 0; i + sizeof key <= b.size(); ++i)
      if (std::memcmp(&b[i], key, sizeof key) == 0) {
        at = i + sizeof key + 4;  // past the names' NULs and the size
        break;
      }
    CHECK(at != 0, "dataWindow attribute not found");
    struct Patch {
      int32_t box[4];
      const char *what;
    } patches[] = {
        {{0, 0, (int32_t)AE_MAX_MAP_DIMENSION, 3}, "width above AE_MAX_MAP_DIMENSION"},
        {{0, 0, 3, (int32_t)AE_MAX_MAP_DIMENSION}, "height above AE_MAX_MAP_DIMENSION"},
        {{0, 0, (1 << 20) - 1, (1 << 15) - 1}, "pixels above AE_MAX_MAP_PIXELS"},
        {{INT32_MIN + 1, 0, INT32_MAX - 1, 3}, "width near 2^32"},
    };
    for (const Patch &pt : patches) {
      if (!at) break;
      std::vector<unsigned char> c = b;
      std::memcpy(&c[at], pt.box, 16);
      write_bytes(path_for("huge.exr"), c.data(), c.size());
      // OpenEXR's own header validation refuses windows whose size
      // overflows int32 before the loader sees them: that is corrupt data.
      expect_failure(path_for("huge.exr"), AE_ERROR_TOO_LARGE, pt.what,
                     pt.box[0] == INT32_MIN + 1 ? AE_ERROR_CORRUPT_DATA : AE_SUCCESS);
    }
  }
}

// ---- truncated and damaged files -------------------------------------------

void test_truncation_and_damage() {
  struct Src {
    const char *name;
    I::Compression comp;
    bool tiled;
    I::PixelType type;
  } srcs[] = {{"t_zip_scan.exr", I::ZIP_COMPRESSION, false, I::HALF},
              {"t_piz_tiled.exr", I::PIZ_COMPRESSION, true, I::FLOAT},
              {"t_rle_scan.exr", I::RLE_COMPRESSION, false, I::FLOAT},
              {"t_b44_tiled.exr", I::B44_COMPRESSION, true, I::HALF},
              {"t_pxr24_scan.exr", I::PXR24_COMPRESSION, false, I::FLOAT},
              {"t_dwaa_scan.exr", I::DWAA_COMPRESSION, false, I::HALF},
              {"t_dwaa_tiled.exr", I::DWAA_COMPRESSION, true, I::FLOAT},
              {"t_dwab_tiled.exr", I::DWAB_COMPRESSION, true, I::HALF},
              {"t_dwab_scan.exr", I::DWAB_COMPRESSION, false, I::HALF},
              {"t_dwab_scan_float.exr", I::DWAB_COMPRESSION, false, I::FLOAT},
              {"t_dwab_tiled_float.exr", I::DWAB_COMPRESSION, true, I::FLOAT},
              {"t_none_scan.exr", I::NO_COMPRESSION, false, I::HALF}};
  uint64_t seed = 0x9E3779B97F4A7C15ull;
  auto next = [&seed]() {
    seed ^= seed << 13;
    seed ^= seed >> 7;
    seed ^= seed << 17;
    return seed;
  };
  for (const Src &s : srcs) {
    WriteSpec spec;
    spec.compression = s.comp;
    spec.tiled = s.tiled;
    std::vector<Plane> p = make_planes({"A", "B", "G", "R"}, s.type, W, H, pattern);
    std::string path = path_for(s.name);
    write_file(path, spec, p);
    std::vector<unsigned char> b = read_bytes(path);
    size_t hdr_end = header_end(b);
    std::string cut = path_for("cut.exr");

    // Every length through the header and offset table, then a spread of
    // lengths through the chunks (and the last byte missing).
    std::vector<size_t> lengths;
    for (size_t n = 0; n < b.size() && n < hdr_end + 256; ++n) lengths.push_back(n);
    for (size_t n = hdr_end + 256; n < b.size(); n += 97) lengths.push_back(n);
    lengths.push_back(b.size() - 1);
    // The intact file loads (DWA: through the C++ fallback, before 3.1.10).
    {
      ae_envmap *map = nullptr;
      ae_status st = ae_envmap_load_exr(path.c_str(), nullptr, &map);
      CHECK(st == AE_SUCCESS, "%s: the intact file: load returned %s", s.name,
            ae_status_string(st));
      if (st == AE_SUCCESS) ae_envmap_release(map);
    }
    size_t wrong = 0, silent = 0, not_null = 0, printed = 0;
    for (size_t n : lengths) {
      write_bytes(cut, b.data(), n);
      ae_envmap *map = sentinel();
      ae_status st;
      {
        StderrCapture quiet;
        st = ae_envmap_load_exr(cut.c_str(), nullptr, &map);
        if (quiet.bytes() != 0) ++printed;
      }
      if (st != AE_ERROR_CORRUPT_DATA && st != AE_ERROR_IO) {
        if (wrong < 3)
          std::fprintf(stderr, "  %s cut at %zu of %zu: %s\n", s.name, n, b.size(),
                       ae_status_string(st));
        ++wrong;
      }
      if (!message_ok("cut.exr")) ++silent;
      if (st == AE_SUCCESS && map != sentinel()) ae_envmap_release(map);
      else if (map != nullptr) ++not_null;
    }
    CHECK(wrong == 0 && silent == 0 && not_null == 0 && printed == 0,
          "%s: %zu truncated lengths: %zu wrong status, %zu without message, %zu handles not "
          "NULL, %zu printed to stderr",
          s.name, lengths.size(), wrong, silent, not_null, printed);

    // Damaged chunks (and offset table): any status but a crash or a leak;
    // failures must say why. Only bytes after the header are changed, so
    // the data window (and the allocation) keeps its size.
    size_t failed_silently = 0, loaded = 0, refused = 0, damaged_printed = 0;
    for (int trial = 0; trial < 60; ++trial) {
      std::vector<unsigned char> c = b;
      int flips = 1 + (int)(next() % 4);
      for (int f = 0; f < flips; ++f) {
        size_t at = hdr_end + (size_t)(next() % (c.size() - hdr_end));
        c[at] = (unsigned char)(trial % 3 == 0 ? next() : c[at] ^ (1u << (next() % 8)));
      }
      write_bytes(path_for("damaged.exr"), c.data(), c.size());
      ae_envmap *map = nullptr;
      ae_status st;
      {
        StderrCapture quiet;
        st = ae_envmap_load_exr(path_for("damaged.exr").c_str(), nullptr, &map);
        if (quiet.bytes() != 0) ++damaged_printed;
      }
      if (st == AE_SUCCESS) {
        ++loaded;
        ae_envmap_release(map);
      } else {
        ++refused;
        if (!message_ok("damaged.exr")) ++failed_silently;
      }
    }
    CHECK(failed_silently == 0, "%s: %zu damaged files failed without a message", s.name,
          failed_silently);
    CHECK(damaged_printed == 0, "%s: %zu damaged files printed to stderr", s.name,
          damaged_printed);
    std::printf("%s: %zu truncations refused; 60 damaged copies: %zu loaded, %zu refused\n",
                s.name, lengths.size(), loaded, refused);
    std::remove(path.c_str());
  }
  std::remove(path_for("cut.exr").c_str());
  std::remove(path_for("damaged.exr").c_str());
}

}  // namespace

int main(int argc, char **argv) {
  g_dir = argc > 1 ? argv[1] : AE_TEST_EXR_DIR;
  mkdir(g_dir.c_str(), 0755);
  struct stat sb;
  if (stat(g_dir.c_str(), &sb) != 0 || !S_ISDIR(sb.st_mode)) {
    std::fprintf(stderr, "cannot create scratch directory %s\n", g_dir.c_str());
    return 2;
  }
  g_created.push_back(g_dir + "/stderr_capture.txt");
  try {
    test_matrix();
    test_layouts();
    test_dwa_layouts();
    test_pixel_policies();
    test_bad_input();
    test_truncation_and_damage();
  } catch (const std::exception &e) {
    ++g_fail;
    std::fprintf(stderr, "FAIL: unexpected exception: %s\n", e.what());
  }
  if (g_fail == 0)
    for (const std::string &p : g_created) std::remove(p.c_str());
  std::printf("%d passed, %d failed\n", g_pass, g_fail);
  return g_fail == 0 ? 0 : 1;
}
