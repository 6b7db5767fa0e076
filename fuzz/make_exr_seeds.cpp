// Writes the small EXR seed files of fuzz/corpus/fuzz_exr/ with the OpenEXR
// C++ library (not built by CMake; run by hand when the seeds need renewing):
//   g++ -std=c++11 fuzz/make_exr_seeds.cpp $(pkg-config --cflags --libs OpenEXR) \
//       -o /tmp/make_exr_seeds && /tmp/make_exr_seeds fuzz/corpus/fuzz_exr
#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfOutputFile.h>
#include <ImfTiledOutputFile.h>
#include <half.h>

#include <cmath>
#include <string>
#include <vector>

using namespace OPENEXR_IMF_NAMESPACE;

static void write(const std::string &path, int w, int h, Compression c, bool tiled, bool y_only,
                  PixelType type) {
  Header hdr(w, h);
  hdr.compression() = c;
  const char *names[3] = {"R", "G", "B"};
  int nch = y_only ? 1 : 3;
  std::vector<std::vector<float>> fdata(nch, std::vector<float>(w * h));
  std::vector<std::vector<half>> hdata(nch, std::vector<half>(w * h));
  for (int k = 0; k < nch; ++k)
    for (int i = 0; i < w * h; ++i) {
      float v = 0.1f + 0.05f * (float)((i * 7 + k) % 13) + (i == 3 ? 5e3f : 0.0f);
      fdata[k][i] = v;
      hdata[k][i] = half(v);
    }
  FrameBuffer fb;
  for (int k = 0; k < nch; ++k) {
    const char *name = y_only ? "Y" : names[k];
    hdr.channels().insert(name, Channel(type));
    char *base = type == FLOAT ? (char *)fdata[k].data() : (char *)hdata[k].data();
    size_t es = type == FLOAT ? sizeof(float) : sizeof(half);
    fb.insert(name, Slice(type, base, es, es * w));
  }
  if (tiled) {
    hdr.setTileDescription(TileDescription(4, 4, ONE_LEVEL));
    TiledOutputFile out(path.c_str(), hdr);
    out.setFrameBuffer(fb);
    out.writeTiles(0, out.numXTiles() - 1, 0, out.numYTiles() - 1);
  } else {
    OutputFile out(path.c_str(), hdr);
    out.setFrameBuffer(fb);
    out.writePixels(h);
  }
}

int main(int argc, char **argv) {
  std::string dir = argc > 1 ? argv[1] : ".";
  struct { Compression c; const char *name; } cs[] = {
      {NO_COMPRESSION, "none"}, {RLE_COMPRESSION, "rle"},     {ZIPS_COMPRESSION, "zips"},
      {ZIP_COMPRESSION, "zip"}, {PIZ_COMPRESSION, "piz"},     {PXR24_COMPRESSION, "pxr24"},
      {B44_COMPRESSION, "b44"}, {B44A_COMPRESSION, "b44a"},   {DWAA_COMPRESSION, "dwaa"},
      {DWAB_COMPRESSION, "dwab"}};
  for (auto &c : cs) {
    write(dir + "/rgb_half_" + c.name + ".exr", 8, 4, c.c, false, false, HALF);
    if (c.c == ZIP_COMPRESSION || c.c == NO_COMPRESSION || c.c == PIZ_COMPRESSION) {
      write(dir + "/y_float_" + c.name + ".exr", 6, 3, c.c, false, true, FLOAT);
      write(dir + "/rgb_half_tiled_" + c.name + ".exr", 9, 5, c.c, true, false, HALF);
    }
  }
  return 0;
}
