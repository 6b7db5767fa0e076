// EXR through the OpenEXR C++ API; PNG through stb_image_write; PFM by hand.
#include "image_io.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfOutputFile.h>

#include <cmath>
#include <cstdio>
#include <exception>
#include <vector>

#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <stb/stb_image_write.h>
#define STB_IMAGE_IMPLEMENTATION
#define STBI_ONLY_HDR
#include <stb/stb_image.h>

#include <cstdlib>
#include <cstring>

extern "C" int rt_write_exr(const char *path, const float *rgb, uint32_t width, uint32_t height) {
  try {
    Imf::Header header((int)width, (int)height);
    header.compression() = Imf::ZIP_COMPRESSION;
    header.channels().insert("R", Imf::Channel(Imf::FLOAT));
    header.channels().insert("G", Imf::Channel(Imf::FLOAT));
    header.channels().insert("B", Imf::Channel(Imf::FLOAT));
    Imf::OutputFile file(path, header);
    Imf::FrameBuffer fb;
    const size_t xs = 3 * sizeof(float), ys = xs * width;
    char *base = (char *)rgb;
    fb.insert("R", Imf::Slice(Imf::FLOAT, base, xs, ys));
    fb.insert("G", Imf::Slice(Imf::FLOAT, base + sizeof(float), xs, ys));
    fb.insert("B", Imf::Slice(Imf::FLOAT, base + 2 * sizeof(float), xs, ys));
    file.setFrameBuffer(fb);
    file.writePixels((int)height);
  } catch (const std::exception &e) {
    std::fprintf(stderr, "rt_write_exr: %s: %s\n", path, e.what());
    return -1;
  }
  return 0;
}

extern "C" int rt_write_pfm(const char *path, const float *rgb, uint32_t width, uint32_t height) {
  FILE *f = std::fopen(path, "wb");
  if (!f) return -1;
  std::fprintf(f, "PF\n%u %u\n-1.0\n", width, height);
  // PFM stores the bottom row first.
  for (uint32_t y = 0; y < height; ++y)
    std::fwrite(rgb + (size_t)(height - 1 - y) * width * 3, sizeof(float), (size_t)width * 3, f);
  int bad = std::ferror(f);
  std::fclose(f);
  return bad ? -1 : 0;
}

static unsigned char srgb8(float v) {
  if (!(v > 0.0f)) return 0;
  if (v >= 1.0f) return 255;
  float s = v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
  return (unsigned char)std::lround(s * 255.0f);
}

extern "C" int rt_write_png(const char *path, const float *rgb, uint32_t width, uint32_t height, float exposure) {
  std::vector<unsigned char> px((size_t)width * height * 3);
  for (size_t i = 0; i < px.size(); ++i) px[i] = srgb8(rgb[i] * exposure);
  return stbi_write_png(path, (int)width, (int)height, 3, px.data(), (int)width * 3) ? 0 : -1;
}

extern "C" float *rt_load_hdr(const char *path, uint32_t *width, uint32_t *height) {
  int w = 0, h = 0, n = 0;
  float *data = stbi_loadf(path, &w, &h, &n, 3);
  if (!data) return nullptr;
  float *out = (float *)std::malloc((size_t)w * h * 3 * sizeof(float));
  if (out) std::memcpy(out, data, (size_t)w * h * 3 * sizeof(float));
  stbi_image_free(data);
  *width = (uint32_t)w;
  *height = (uint32_t)h;
  return out;
}
