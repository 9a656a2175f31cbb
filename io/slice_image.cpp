#include "io/slice_image.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfOutputFile.h>
#include <ImfStringAttribute.h>
#include <zlib.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

#include "io/atomic_file.h"

namespace hexrefine::io {

namespace {

// Colour by level: cool to warm, readable on screen and in print.
void levelColour(int L, float rgb[3]) {
    static const float palette[8][3] = {{0.62f, 0.70f, 0.80f}, {0.45f, 0.75f, 0.45f}, {0.95f, 0.85f, 0.35f},
                                        {0.95f, 0.55f, 0.25f}, {0.85f, 0.25f, 0.25f}, {0.65f, 0.30f, 0.70f},
                                        {0.35f, 0.35f, 0.80f}, {0.20f, 0.60f, 0.60f}};
    for (int c = 0; c < 3; ++c) rgb[c] = palette[std::min(L, 7)][c];
}

void pixelColour(const SliceImage& img, const HexMesh& m, size_t i, float rgb[3]) {
    if (!img.surface.empty() && img.surface[i]) {  // the object's surface, over everything
        rgb[0] = 0.85f, rgb[1] = 0.05f, rgb[2] = 0.05f;
        return;
    }
    const int32_t h = img.hex[i];
    if (h < 0) {
        rgb[0] = rgb[1] = rgb[2] = 1.0f;
        return;
    }
    levelColour(m.level[size_t(h)], rgb);
    if (img.border[i])
        for (int c = 0; c < 3; ++c) rgb[c] *= 0.25f;
}

// Image row r (top = high v) to slice row.
size_t sliceRow(const SliceImage& img, int r) { return size_t(img.height - 1 - r); }

}  // namespace

void writeSliceExr(const std::string& path, const SliceImage& img, const HexMesh& m, const BigVector<float>& sj) {
    const size_t w = size_t(img.width), h = size_t(img.height);
    std::vector<float> level(w * h), tmpl(w * h), quality(w * h), R(w * h), G(w * h), B(w * h), sdf(w * h);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (int r = 0; r < img.height; ++r)
        for (size_t x = 0; x < w; ++x) {
            const size_t src = sliceRow(img, r) * w + x, dst = size_t(r) * w + x;
            const int32_t hx = img.hex[src];
            level[dst] = hx < 0 ? nan : float(m.level[size_t(hx)]);
            tmpl[dst] = hx < 0 ? nan : float(int(m.origin[size_t(hx)]));
            quality[dst] = hx < 0 ? nan : sj[size_t(hx)];
            sdf[dst] = img.sdf.empty() ? nan : img.sdf[src];
            float rgb[3];
            pixelColour(img, m, src, rgb);
            R[dst] = rgb[0], G[dst] = rgb[1], B[dst] = rgb[2];
        }
    try {
        Imf::Header header(img.width, img.height);
        for (const char* c : {"level", "template", "quality", "R", "G", "B"})
            header.channels().insert(c, Imf::Channel(Imf::FLOAT));
        if (!img.sdf.empty()) header.channels().insert("sdf", Imf::Channel(Imf::FLOAT));
        char desc[160];
        std::snprintf(desc, sizeof desc, "hexrefine slice %c=%g, pixel %g", "xyz"[img.axis], img.value, img.pixel);
        header.insert("comments", Imf::StringAttribute(desc));
        Imf::OutputFile out(path.c_str(), header);
        Imf::FrameBuffer fb;
        const std::vector<float>* chans[7] = {&level, &tmpl, &quality, &R, &G, &B, &sdf};
        const char* names[7] = {"level", "template", "quality", "R", "G", "B", "sdf"};
        for (int c = 0; c < (img.sdf.empty() ? 6 : 7); ++c)
            fb.insert(names[c], Imf::Slice(Imf::FLOAT, (char*)chans[c]->data(), sizeof(float), sizeof(float) * w));
        out.setFrameBuffer(fb);
        out.writePixels(img.height);
    } catch (const std::exception& e) {
        throw IoError("cannot write " + path + ": " + e.what());
    }
}

void writeSlicePng(const std::string& path, const SliceImage& img, const HexMesh& m, const BigVector<float>&) {
    const size_t w = size_t(img.width), h = size_t(img.height);
    std::vector<uint8_t> raw;
    raw.reserve((3 * w + 1) * h);
    for (int r = 0; r < img.height; ++r) {
        raw.push_back(0);  // filter: none
        for (size_t x = 0; x < w; ++x) {
            float rgb[3];
            pixelColour(img, m, sliceRow(img, r) * w + x, rgb);
            for (float c : rgb) raw.push_back(uint8_t(std::lround(std::clamp(c, 0.f, 1.f) * 255)));
        }
    }
    uLongf zlen = compressBound(uLong(raw.size()));
    std::vector<uint8_t> z(zlen);
    if (compress2(z.data(), &zlen, raw.data(), uLong(raw.size()), 9) != Z_OK) throw IoError("cannot compress " + path);
    z.resize(zlen);
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) throw IoError("cannot write " + path + ": " + std::strerror(errno));
    auto be32 = [](uint32_t v, uint8_t* b) {
        b[0] = uint8_t(v >> 24), b[1] = uint8_t(v >> 16), b[2] = uint8_t(v >> 8), b[3] = uint8_t(v);
    };
    bool ok = std::fwrite("\x89PNG\r\n\x1a\n", 1, 8, f) == 8;
    auto chunk = [&](const char* type, const uint8_t* data, size_t n) {
        uint8_t len[4], crcb[4];
        be32(uint32_t(n), len);
        uLong crc = crc32(0, reinterpret_cast<const Bytef*>(type), 4);
        if (n) crc = crc32(crc, data, uInt(n));
        be32(uint32_t(crc), crcb);
        ok = ok && std::fwrite(len, 1, 4, f) == 4 && std::fwrite(type, 1, 4, f) == 4 &&
             (n == 0 || std::fwrite(data, 1, n, f) == n) && std::fwrite(crcb, 1, 4, f) == 4;
    };
    uint8_t ihdr[13];
    be32(uint32_t(w), ihdr);
    be32(uint32_t(h), ihdr + 4);
    ihdr[8] = 8, ihdr[9] = 2, ihdr[10] = 0, ihdr[11] = 0, ihdr[12] = 0;  // 8-bit RGB
    chunk("IHDR", ihdr, 13);
    chunk("IDAT", z.data(), z.size());
    chunk("IEND", nullptr, 0);
    ok = std::fclose(f) == 0 && ok;
    if (!ok) throw IoError("write failed for " + path);
}

}  // namespace hexrefine::io
