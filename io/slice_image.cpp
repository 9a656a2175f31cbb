#include "io/slice_image.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfOutputFile.h>
#include <ImfStringAttribute.h>
#include <tbb/parallel_for.h>
#include <zlib.h>

#include <algorithm>

#include <cmath>
#include <cstdio>
#include <limits>

#include "io/atomic_file.h"
#include "io/output_file.h"

namespace hexrefine::io {

namespace {

// Colour by level: cool to warm, readable on screen and in print.
void levelColour(int L, float rgb[3]) {
    static const float palette[8][3] = {{0.62f, 0.70f, 0.80f}, {0.45f, 0.75f, 0.45f}, {0.95f, 0.85f, 0.35f},
                                        {0.95f, 0.55f, 0.25f}, {0.85f, 0.25f, 0.25f}, {0.65f, 0.30f, 0.70f},
                                        {0.35f, 0.35f, 0.80f}, {0.20f, 0.60f, 0.60f}};
    for (int c = 0; c < 3; ++c) rgb[c] = palette[std::min(L, 7)][c];
}

void pixelColour(const SliceImage& img, size_t i, float rgb[3]) {
    if (!img.surface.empty() && img.surface[i]) {  // the object's surface, over everything
        rgb[0] = 0.85f, rgb[1] = 0.05f, rgb[2] = 0.05f;
        return;
    }
    if (img.hex[i] < 0) {
        rgb[0] = rgb[1] = rgb[2] = 1.0f;
        return;
    }
    levelColour(img.level[i], rgb);
    if (img.border[i])
        for (int c = 0; c < 3; ++c) rgb[c] *= 0.25f;
}

// Image row r (top = high v) to slice row.
size_t sliceRow(const SliceImage& img, int r) { return size_t(img.height - 1 - r); }

// A zlib stream of `raw`, deflated in fixed 1 MiB blocks on every core (each block
// primed with the 32 KiB before it, so matches still reach back), joined by sync
// flushes. The bytes depend on the data only, not on the thread count.
std::vector<uint8_t> zlibParallel(const std::vector<uint8_t>& raw) {
    constexpr size_t kBlock = size_t(1) << 20, kWindow = size_t(1) << 15;
    const size_t blocks = std::max<size_t>(1, (raw.size() + kBlock - 1) / kBlock);
    std::vector<std::vector<uint8_t>> parts(blocks);
    std::vector<uLong> adler(blocks);
    tbb::parallel_for(size_t(0), blocks, [&](size_t b) {
        const size_t lo = b * kBlock, n = std::min(raw.size(), lo + kBlock) - lo;
        z_stream z{};
        if (deflateInit2(&z, 9, Z_DEFLATED, -15, 9, Z_DEFAULT_STRATEGY) != Z_OK) throw IoError("zlib: out of memory");
        if (lo > 0) {
            const size_t d = std::min(kWindow, lo);
            if (deflateSetDictionary(&z, raw.data() + lo - d, uInt(d)) != Z_OK) {
                deflateEnd(&z);
                throw IoError("zlib: cannot prime a block");
            }
        }
        parts[b].resize(deflateBound(&z, uLong(n)) + 16);
        z.next_in = const_cast<Bytef*>(raw.data() + lo);
        z.avail_in = uInt(n);
        z.next_out = parts[b].data();
        z.avail_out = uInt(parts[b].size());
        const int rc = deflate(&z, b + 1 == blocks ? Z_FINISH : Z_SYNC_FLUSH);
        parts[b].resize(parts[b].size() - z.avail_out);
        deflateEnd(&z);
        // All input consumed and room to spare, or the block did not fit its bound.
        if (rc != (b + 1 == blocks ? Z_STREAM_END : Z_OK) || z.avail_in != 0 || z.avail_out == 0)
            throw IoError("zlib: deflate failed");
        adler[b] = adler32(adler32(0, nullptr, 0), raw.data() + lo, uInt(n));
    });
    std::vector<uint8_t> out = {0x78, 0xDA};  // zlib header: deflate, 32 KiB window, best compression
    uLong sum = adler32(0, nullptr, 0);
    for (size_t b = 0; b < blocks; ++b) {
        out.insert(out.end(), parts[b].begin(), parts[b].end());
        const size_t lo = b * kBlock, n = std::min(raw.size(), lo + kBlock) - lo;
        sum = adler32_combine(sum, adler[b], z_off_t(n));
    }
    for (int k = 3; k >= 0; --k) out.push_back(uint8_t(sum >> (8 * k)));
    return out;
}

}  // namespace

void writeSliceExr(const std::string& path, const SliceImage& img) {
    const size_t w = size_t(img.width), h = size_t(img.height);
    std::vector<float> level(w * h), tmpl(w * h), quality(w * h), R(w * h), G(w * h), B(w * h), sdf(w * h);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    tbb::parallel_for(0, img.height, [&](int r) {
        for (size_t x = 0; x < w; ++x) {
            const size_t src = sliceRow(img, r) * w + x, dst = size_t(r) * w + x;
            const bool none = img.hex[src] < 0;
            level[dst] = none ? nan : float(img.level[src]);
            tmpl[dst] = none ? nan : float(int(img.tmpl[src]));
            quality[dst] = none ? nan : img.quality[src];
            sdf[dst] = img.sdf.empty() ? nan : img.sdf[src];
            float rgb[3];
            pixelColour(img, src, rgb);
            R[dst] = rgb[0], G[dst] = rgb[1], B[dst] = rgb[2];
        }
    });
    try {
        Imf::Header header(img.width, img.height);
        for (const char* c : {"level", "template", "quality", "R", "G", "B"})
            header.channels().insert(c, Imf::Channel(Imf::FLOAT));
        if (!img.sdf.empty()) header.channels().insert("sdf", Imf::Channel(Imf::FLOAT));
        char desc[160];
        std::snprintf(desc, sizeof desc, "hexrefine slice %c=%g, pixel %g", "xyz"[img.axis], img.value, img.pixel);
        header.insert("comments", Imf::StringAttribute(desc));
        // OpenEXR compresses on one thread unless its global thread pool is sized, which is
        // process-wide state a library should not change: the caller may.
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

void writeSlicePng(const std::string& path, const SliceImage& img) {
    const size_t w = size_t(img.width), h = size_t(img.height);
    const size_t stride = 3 * w + 1;  // a filter byte (none), then RGB
    std::vector<uint8_t> raw(stride * h);
    tbb::parallel_for(size_t(0), h, [&](size_t r) {
        uint8_t* row = raw.data() + r * stride;
        row[0] = 0;
        for (size_t x = 0; x < w; ++x) {
            float rgb[3];
            pixelColour(img, sliceRow(img, int(r)) * w + x, rgb);
            for (int c = 0; c < 3; ++c) row[1 + 3 * x + size_t(c)] = uint8_t(std::lround(std::clamp(rgb[c], 0.f, 1.f) * 255));
        }
    });
    const std::vector<uint8_t> z = zlibParallel(raw);
    OutputFile o(path);
    auto be32 = [](uint32_t v, uint8_t* b) {
        b[0] = uint8_t(v >> 24), b[1] = uint8_t(v >> 16), b[2] = uint8_t(v >> 8), b[3] = uint8_t(v);
    };
    o.write("\x89PNG\r\n\x1a\n", 8);
    auto chunk = [&](const char* type, const uint8_t* data, size_t n) {
        uint8_t len[4], crcb[4];
        be32(uint32_t(n), len);
        uLong crc = crc32(0, reinterpret_cast<const Bytef*>(type), 4);
        if (n) crc = crc32(crc, data, uInt(n));
        be32(uint32_t(crc), crcb);
        o.write(len, 4);
        o.write(type, 4);
        o.write(data, n);
        o.write(crcb, 4);
    };
    uint8_t ihdr[13];
    be32(uint32_t(w), ihdr);
    be32(uint32_t(h), ihdr + 4);
    ihdr[8] = 8, ihdr[9] = 2, ihdr[10] = 0, ihdr[11] = 0, ihdr[12] = 0;  // 8-bit RGB
    chunk("IHDR", ihdr, 13);
    chunk("IDAT", z.data(), z.size());
    chunk("IEND", nullptr, 0);
    o.close();
}

}  // namespace hexrefine::io
