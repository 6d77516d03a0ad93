// The readers of io/ against a corpus of broken input generated here: every case gives a message
// naming the file, line or value, never a crash, a hang or a giant allocation.
#include <gtest/gtest.h>

#include "tests/temp_dir.hpp"

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>

#include "io/camera.hpp"
#include "io/image_io.hpp"
#include "io/mesh_io.hpp"
#include "io/sequence.hpp"
#include "io/trajectory.hpp"

namespace fs = std::filesystem;
using namespace vscan;
using vscan::test_util::TempDir;

namespace {

constexpr int kWidth = 32, kHeight = 24;

double stamp(int k) { return 1000.0 + k / 30.0; }

std::string stamp_text(int k) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%.6f", stamp(k));
    return buffer;
}

std::string depth_file(int k) { return "depth/" + stamp_text(k) + ".png"; }
std::string rgb_file(int k) { return "rgb/" + stamp_text(k) + ".png"; }

/// `frames` frames of a tilted plane with TumSequenceWriter (rgb.txt, depth.txt, PNGs).
void write_sequence(const std::string& dir, int frames) {
    TumSequenceWriter writer(dir, 5000.0);
    for (int k = 0; k < frames; ++k) {
        DepthImage depth(kWidth, kHeight);
        ColorImage color(kWidth, kHeight, Rgb8(10, 20, 30));
        for (int v = 0; v < kHeight; ++v)
            for (int u = 0; u < kWidth; ++u) depth(u, v) = 1.0f + 0.01f * u + 0.02f * v;
        writer.write_frame(stamp(k), depth, color);
    }
    writer.finish();
}

SequenceOptions small_options() {
    SequenceOptions options;
    options.intrinsics = parse_intrinsics("30,30,15.5,11.5", kWidth, kHeight);
    return options;
}

std::string error_of(const std::function<void()>& f) {
    try {
        f();
    } catch (const std::exception& e) {
        return e.what();
    }
    return "";
}

void write_text(const std::string& path, const std::string& text) {
    std::ofstream(path, std::ios::binary | std::ios::trunc) << text;
}

std::string read_bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

uint32_t crc32(const unsigned char* p, size_t n) {
    uint32_t c = 0xffffffffu;
    for (size_t i = 0; i < n; ++i) {
        c ^= p[i];
        for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
    }
    return c ^ 0xffffffffu;
}

void put_be32(std::string& s, uint32_t v) {
    for (int shift = 24; shift >= 0; shift -= 8) s.push_back(char((v >> shift) & 0xff));
}

/// A PNG that is valid up to its header (correct IHDR CRC) and declares w x h 16-bit grey
/// pixels, followed by a tiny IDAT and IEND: a decoder that trusts the header allocates
/// w * h * 2 bytes before it finds the data missing.
std::string lying_png(uint32_t w, uint32_t h) {
    std::string png("\x89PNG\r\n\x1a\n", 8);
    std::string ihdr = "IHDR";
    put_be32(ihdr, w);
    put_be32(ihdr, h);
    ihdr += std::string("\x10\x00\x00\x00\x00", 5);  // 16-bit, greyscale, deflate, no interlace
    put_be32(png, 13);
    png += ihdr;
    put_be32(png, crc32(reinterpret_cast<const unsigned char*>(ihdr.data()), ihdr.size()));
    const std::string idat =
        std::string("IDAT") + std::string("\x78\x9c\x03\x00\x00\x00\x00\x01", 8);
    put_be32(png, 8);
    png += idat;
    put_be32(png, crc32(reinterpret_cast<const unsigned char*>(idat.data()), idat.size()));
    put_be32(png, 0);
    png += "IEND";
    put_be32(png, crc32(reinterpret_cast<const unsigned char*>("IEND"), 4));
    return png;
}

bool contains(const std::string& haystack, const std::string& needle) {
    return haystack.find(needle) != std::string::npos;
}

bool any_contains(const std::vector<std::string>& lines, const std::string& needle) {
    for (const auto& l : lines)
        if (contains(l, needle)) return true;
    return false;
}

/// A sequence with `frames` frames where frame `bad` has been broken by `breaker(dir)`.
struct Broken {
    TempDir dir;
    explicit Broken(const std::string& name, int frames = 3) : dir(name) {
        write_sequence(dir.path.string(), frames);
    }
    std::string file(const std::string& f) const { return dir.file(f); }
    /// The error of loading frame k ("" when it decodes).
    std::string load_error(size_t k) const {
        const TumSequence seq(dir.path.string(), small_options());
        return error_of([&] { (void)seq.load(k); });
    }
};

}  // namespace

// ---- images -----------------------------------------------------------------------------------

TEST(BadImage, MissingFileIsNamed) {
    Broken b("bad_missing");
    fs::remove(b.file(depth_file(1)));
    const std::string e = b.load_error(1);
    EXPECT_TRUE(contains(e, b.file(depth_file(1)))) << e;
    EXPECT_TRUE(contains(e, "does not exist")) << e;
    EXPECT_EQ(b.load_error(0), "");
    EXPECT_EQ(b.load_error(2), "");
}

TEST(BadImage, ZeroSizeFileIsNamed) {
    Broken b("bad_empty");
    write_text(b.file(depth_file(1)), "");
    write_text(b.file(rgb_file(2)), "");
    const std::string e = b.load_error(1);
    EXPECT_TRUE(contains(e, b.file(depth_file(1))) && contains(e, "empty")) << e;
    const std::string c = b.load_error(2);
    EXPECT_TRUE(contains(c, b.file(rgb_file(2))) && contains(c, "empty")) << c;
}

TEST(BadImage, TruncatedPngIsNamed) {
    Broken b("bad_truncated");
    for (const double keep : {0.5, 0.1}) {
        const std::string bytes = read_bytes(b.file(depth_file(0)));
        write_text(b.file(depth_file(1)), bytes.substr(0, size_t(double(bytes.size()) * keep)));
        const std::string e = b.load_error(1);
        EXPECT_TRUE(contains(e, b.file(depth_file(1)))) << keep << ": " << e;
    }
    // Cut inside the header (after the signature): the header reader says so.
    write_text(b.file(depth_file(1)), read_bytes(b.file(depth_file(0))).substr(0, 12));
    const std::string e = b.load_error(1);
    EXPECT_TRUE(contains(e, b.file(depth_file(1)))) << e;
    // Garbage that is no image at all.
    write_text(b.file(rgb_file(2)), "this is not an image\n");
    const std::string g = b.load_error(2);
    EXPECT_TRUE(contains(g, b.file(rgb_file(2))) && contains(g, "cannot decode")) << g;
}

TEST(BadImage, EightBitDepthIsNamed) {
    Broken b("bad_8bit");
    // An RGB PNG of the right size in place of the depth map.
    fs::copy_file(b.file(rgb_file(1)), b.file(depth_file(1)), fs::copy_options::overwrite_existing);
    const std::string e = b.load_error(1);
    EXPECT_TRUE(contains(e, b.file(depth_file(1))) && contains(e, "16-bit")) << e;
}

TEST(BadImage, WrongDimensionsAreRefusedBeforeDecoding) {
    Broken b("bad_size");
    write_png16(b.file(depth_file(1)), Image<uint16_t>(kWidth + 1, kHeight, 5000));
    const std::string e = b.load_error(1);
    EXPECT_TRUE(contains(e, b.file(depth_file(1))) && contains(e, "33x24") && contains(e, "32x24"))
        << e;
    write_rgb_png(b.file(rgb_file(2)), ColorImage(kWidth, kHeight - 1, Rgb8::Zero()));
    const std::string c = b.load_error(2);
    EXPECT_TRUE(contains(c, b.file(rgb_file(2))) && contains(c, "32x23")) << c;
}

TEST(BadImage, AbsurdDeclaredSizeIsNotDecoded) {
    Broken b("bad_absurd");
    write_text(b.file(depth_file(1)), lying_png(100000, 100000));
    const auto size = read_png_size(b.file(depth_file(1)));
    ASSERT_TRUE(size);
    EXPECT_EQ(size->width, 100000);
    EXPECT_EQ(size->height, 100000);
    // In a sequence: refused against the camera size, before any decoding.
    const std::string e = b.load_error(1);
    EXPECT_TRUE(contains(e, b.file(depth_file(1))) && contains(e, "100000x100000")) << e;
    // Read directly: refused by the size bound (OpenCV itself would allow 2^30 pixels).
    const std::string d = error_of([&] { (void)read_png16(b.file(depth_file(1))); });
    EXPECT_TRUE(contains(d, b.file(depth_file(1))) && contains(d, "100000x100000")) << d;
    write_text(b.file(depth_file(1)), lying_png(16000, 16000));  // 2^28 pixels, each side legal
    const std::string big = error_of([&] { (void)read_depth(b.file(depth_file(1)), 5000); });
    EXPECT_TRUE(contains(big, "16000x16000")) << big;
    write_text(b.file(depth_file(1)), lying_png(0x80000000u, 1));
    const std::string huge = error_of([&] { (void)read_png16(b.file(depth_file(1))); });
    EXPECT_TRUE(contains(huge, b.file(depth_file(1)))) << huge;
    // A lying header of the camera's own size: decoding starts and fails on the missing data.
    write_text(b.file(depth_file(1)), lying_png(kWidth, kHeight));
    const std::string small = b.load_error(1);
    EXPECT_TRUE(contains(small, b.file(depth_file(1)))) << small;
}

TEST(BadImage, DirectoryInPlaceOfImage) {
    Broken b("bad_dir");
    fs::remove(b.file(depth_file(1)));
    fs::create_directories(b.file(depth_file(1)));
    const std::string e = b.load_error(1);
    EXPECT_TRUE(contains(e, b.file(depth_file(1))) && contains(e, "directory")) << e;
}

TEST(BadImage, PngSizeOfOtherFiles) {
    TempDir dir("bad_pngsize");
    write_text(dir.file("a.jpg"), "\xff\xd8\xff\xe0 not a png");
    EXPECT_FALSE(read_png_size(dir.file("a.jpg")));
    write_text(dir.file("short.png"), "\x89PNG");
    EXPECT_FALSE(read_png_size(dir.file("short.png")));
    EXPECT_THROW((void)read_png_size(dir.file("missing.png")), std::runtime_error);
    write_png16(dir.file("ok.png"), Image<uint16_t>(7, 5, 1));
    const auto size = read_png_size(dir.file("ok.png"));
    ASSERT_TRUE(size);
    EXPECT_EQ(size->width, 7);
    EXPECT_EQ(size->height, 5);
}

TEST(BadImage, PrefetcherReportsEachBadFrameAndDecodesTheRest) {
    Broken b("bad_prefetch", 6);
    write_text(b.file(depth_file(1)), "");
    fs::remove(b.file(rgb_file(2)));
    write_text(b.file(depth_file(4)), lying_png(100000, 100000));
    const TumSequence seq(b.dir.path.string(), small_options());
    Prefetcher prefetcher(seq, 2);
    std::vector<std::string> errors(6);
    size_t count = 0;
    while (auto item = prefetcher.next()) {
        if (!item->frame) errors[item->index] = item->error;
        ++count;
    }
    EXPECT_EQ(count, 6u);
    EXPECT_TRUE(contains(errors[1], depth_file(1))) << errors[1];
    EXPECT_TRUE(contains(errors[2], rgb_file(2))) << errors[2];
    EXPECT_TRUE(contains(errors[4], depth_file(4))) << errors[4];
    for (int k : {0, 3, 5}) EXPECT_EQ(errors[size_t(k)], "") << k;
}

// ---- lists --------------------------------------------------------------------------------------

TEST(BadList, GarbageLinesNameFileAndLine) {
    Broken b("bad_garbage");
    const std::string dir = b.dir.path.string();
    const std::string depth = b.file("depth.txt");
    const std::pair<const char*, const char*> cases[] = {
        {"# ok\n1000.0 depth/a.png\nbogus\n", ":3:"},
        {"1000.0 depth/a.png extra\n", ":1:"},
        {"abc depth/a.png\n", ":1:"},
        {"\n\n1000.0x depth/a.png\n", ":3:"},
        {"nan depth/a.png\n", ":1:"},
        {"inf depth/a.png\n", ":1:"},
        {"1000.0 depth/a.png\n\x01\x02\xff\xfe garbage\n", ":2:"},
    };
    for (const auto& [text, where] : cases) {
        write_text(depth, text);
        const std::string e = error_of([&] { TumSequence s(dir, small_options()); });
        EXPECT_TRUE(contains(e, depth + where)) << text << " -> " << e;
    }
    write_sequence(dir, 3);
    write_text(b.file("rgb.txt"), "1000.0 rgb/a.png\n1000.1\n");
    const std::string e = error_of([&] { TumSequence s(dir, small_options()); });
    EXPECT_TRUE(contains(e, b.file("rgb.txt") + ":2:")) << e;
    write_text(b.file("associations.txt"), "1000.0 rgb/a.png 1000.0\n");
    const std::string a = error_of([&] { TumSequence s(dir, small_options()); });
    EXPECT_TRUE(contains(a, b.file("associations.txt") + ":1:")) << a;
    write_text(b.file("associations.txt"), "1000.0 rgb/a.png nan depth/a.png\n");
    const std::string n = error_of([&] { TumSequence s(dir, small_options()); });
    EXPECT_TRUE(contains(n, b.file("associations.txt") + ":1:") && contains(n, "'nan'")) << n;
}

TEST(BadList, NulBytesInsideLineAreGarbage) {
    std::istringstream in(std::string("1000.0 depth/a.png\n10\0\0.5 x.png\n", 32));
    const std::string e = error_of([&] { (void)parse_file_list(in, "depth.txt"); });
    EXPECT_TRUE(contains(e, "depth.txt:2:")) << e;
}

TEST(BadList, DuplicateLinesAreDroppedWithAWarning) {
    Broken b("bad_duplicate", 4);
    const std::string dir = b.dir.path.string();
    std::string depth = "# depth\n";
    for (int k = 0; k < 4; ++k) depth += stamp_text(k) + " " + depth_file(k) + "\n";
    depth += stamp_text(2) + " " + depth_file(2) + "\n";  // line 6 repeats line 4
    write_text(b.file("depth.txt"), depth);
    const TumSequence seq(dir, small_options());
    EXPECT_EQ(seq.size(), 4u);
    EXPECT_TRUE(any_contains(seq.warnings(), b.file("depth.txt") + ":6:")) << seq.warnings().size();
    EXPECT_TRUE(any_contains(seq.warnings(), "repeats line 4"));
    for (size_t k = 0; k < seq.size(); ++k)
        EXPECT_EQ(seq.entries()[k].depth_path, depth_file(int(k)));

    std::string assoc;
    for (int k : {0, 1, 1, 2, 3})
        assoc +=
            stamp_text(k) + " " + rgb_file(k) + " " + stamp_text(k) + " " + depth_file(k) + "\n";
    write_text(b.file("associations.txt"), assoc);
    const TumSequence a(dir, small_options());
    EXPECT_EQ(a.size(), 4u);
    EXPECT_TRUE(any_contains(a.warnings(), b.file("associations.txt") + ":3:"));
}

TEST(BadList, UnsortedStampsAreReported) {
    Broken b("bad_unsorted", 4);
    const std::string dir = b.dir.path.string();
    std::string depth;
    for (int k : {2, 0, 3, 1}) depth += stamp_text(k) + " " + depth_file(k) + "\n";
    write_text(b.file("depth.txt"), depth);
    const TumSequence seq(dir, small_options());
    ASSERT_EQ(seq.size(), 4u);
    // rgb/depth lists are associated in time order whatever the file order.
    for (size_t k = 0; k < 4; ++k) {
        EXPECT_EQ(seq.entries()[k].depth_path, depth_file(int(k)));
        EXPECT_EQ(seq.entries()[k].rgb_path, rgb_file(int(k)));
    }
    EXPECT_TRUE(any_contains(seq.warnings(), b.file("depth.txt") + ":2:"));
    EXPECT_TRUE(any_contains(seq.warnings(), "earlier"));
    EXPECT_FALSE(any_contains(seq.warnings(), "rgb.txt"));

    // associations.txt is used in file order (it is the user's explicit list), with a warning.
    std::string assoc;
    for (int k : {0, 2, 1, 3})
        assoc +=
            stamp_text(k) + " " + rgb_file(k) + " " + stamp_text(k) + " " + depth_file(k) + "\n";
    write_text(b.file("associations.txt"), assoc);
    const TumSequence a(dir, small_options());
    ASSERT_EQ(a.size(), 4u);
    EXPECT_EQ(a.entries()[1].depth_path, depth_file(2));
    EXPECT_TRUE(any_contains(a.warnings(), b.file("associations.txt") + ":3:"));
}

TEST(BadList, ManyWarningsAreSummarised) {
    Broken b("bad_many", 2);
    std::string depth;
    for (int k = 0; k < 40; ++k) depth += stamp_text(0) + " " + depth_file(0) + "\n";
    write_text(b.file("depth.txt"), depth);
    const TumSequence seq(b.dir.path.string(), small_options());
    EXPECT_EQ(seq.size(), 1u);
    EXPECT_LE(seq.warnings().size(), 6u);
    EXPECT_TRUE(any_contains(seq.warnings(), "34 more duplicate lines ignored"));
}

TEST(BadList, NoMatchingStampsSaysHowFarApart) {
    Broken b("bad_nomatch");
    write_text(b.file("rgb.txt"), "2000.0 " + rgb_file(0) + "\n2000.5 " + rgb_file(1) + "\n");
    const std::string e = error_of([&] { TumSequence s(b.dir.path.string(), small_options()); });
    EXPECT_TRUE(contains(e, "no frames") && contains(e, "2000.000000 .. 2000.500000") &&
                contains(e, "1000.000000"))
        << e;
}

TEST(BadList, EmptySequences) {
    TempDir dir("bad_emptyseq");
    const std::string d = dir.path.string();
    const std::string none = error_of([&] { TumSequence s(d, small_options()); });
    EXPECT_TRUE(contains(none, d) && contains(none, "neither")) << none;
    write_text(dir.file("depth.txt"), "# only comments\n\n");
    // Without rgb.txt the sequence is depth-only; an empty depth list still has no frames.
    const std::string no_rgb = error_of([&] { TumSequence s(d, small_options()); });
    EXPECT_TRUE(contains(no_rgb, d) && contains(no_rgb, "no frames")) << no_rgb;
    write_text(dir.file("rgb.txt"), "");
    const std::string empty = error_of([&] { TumSequence s(d, small_options()); });
    EXPECT_TRUE(contains(empty, d) && contains(empty, "no frames")) << empty;
    write_text(dir.file("associations.txt"), "# nothing\n");
    const std::string assoc = error_of([&] { TumSequence s(d, small_options()); });
    EXPECT_TRUE(contains(assoc, "no frames")) << assoc;
    const std::string missing = d + "/nope";
    const std::string m = error_of([&] { TumSequence s(missing, small_options()); });
    EXPECT_TRUE(contains(m, missing) && contains(m, "does not exist")) << m;
}

TEST(BadList, StreamParsersMatchTheFileReaders) {
    std::istringstream lists("# c\n1.5 a.png\r\n\n2.5\tb.png\n");
    const auto list = parse_file_list(lists, "rgb.txt");
    ASSERT_EQ(list.size(), 2u);
    EXPECT_EQ(list[1].path, "b.png");
    EXPECT_EQ(list[1].line, 4u);
    std::istringstream assoc("1 depth/a.png 1.01 rgb/a.png\n");
    const auto entries = parse_associations(assoc, "associations.txt");
    ASSERT_EQ(entries.size(), 1u);
    EXPECT_EQ(entries[0].rgb_path, "rgb/a.png");
    EXPECT_DOUBLE_EQ(entries[0].rgb_timestamp, 1.01);
}

// ---- camera and intrinsics ----------------------------------------------------------------------

TEST(BadCamera, IntrinsicsNameTheValue) {
    auto message = [](const std::string& text) {
        return error_of([&] { (void)parse_intrinsics(text); });
    };
    EXPECT_TRUE(contains(message("nan,1,2,3"), "'nan'"));
    EXPECT_TRUE(contains(message("0,1,2,3"), "positive"));
    EXPECT_TRUE(contains(message("1,0,2,3"), "positive"));
    EXPECT_TRUE(contains(message("1,1,nan,3"), "'nan'"));
    EXPECT_TRUE(contains(message("1,1,2,-inf"), "'-inf'"));
    EXPECT_TRUE(contains(message("1,1,2,3,4"), "got 5"));
    EXPECT_TRUE(contains(message("1,1,2,3,64,48,1"), "6"));
    EXPECT_TRUE(contains(message("1,1,2,3,100000,100000"), "'100000"));
    EXPECT_TRUE(contains(message("1,1,2,3,64.5,48"), "'64.5"));
    EXPECT_TRUE(contains(message("1,1,2,3,0,48"), "whole number"));
    EXPECT_TRUE(contains(message("1,1,2,3,1e300,48"), "whole number"));
    EXPECT_TRUE(contains(message(std::string(400, '9')), "not a number"));
    EXPECT_THROW((void)parse_intrinsics("1,1,2,3", 100000, 10), std::invalid_argument);
    const Intrinsics k = parse_intrinsics("60,61,31.5,23.5,64,48");
    EXPECT_EQ(k.width, 64);
    EXPECT_EQ(k.height, 48);
    EXPECT_DOUBLE_EQ(k.fy, 61);
}

TEST(BadCamera, UnknownPresetIsNamed) {
    Broken b("bad_camera");
    SequenceOptions options;
    options.camera = "kinect-v9";
    const std::string e = error_of([&] { TumSequence s(b.dir.path.string(), options); });
    EXPECT_TRUE(contains(e, "'kinect-v9'") && contains(e, "tum-fr1")) << e;
    options.camera.clear();
    options.intrinsics = Intrinsics{};  // all zero focal lengths
    const std::string z = error_of([&] { TumSequence s(b.dir.path.string(), options); });
    EXPECT_TRUE(contains(z, "not valid")) << z;
    options.intrinsics = parse_intrinsics("30,30,15.5,11.5", kWidth, kHeight);
    options.intrinsics->fx = std::nan("");
    EXPECT_THROW(TumSequence(b.dir.path.string(), options), std::invalid_argument);
}

// ---- trajectories and meshes --------------------------------------------------------------------

TEST(BadTrajectory, GarbageInAStreamNamesTheLine) {
    std::istringstream in("# t\n1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 2\n");
    const std::string e = error_of([&] { (void)read_trajectory(in, "gt.txt"); });
    EXPECT_TRUE(contains(e, "gt.txt:3:") && contains(e, "norm")) << e;
    std::istringstream nan("1 nan 0 0 0 0 0 1\n");
    EXPECT_TRUE(contains(error_of([&] { (void)read_trajectory(nan, "gt.txt"); }), "gt.txt:1:"));
    std::istringstream zero("1 0 0 0 0 0 0 0\n");
    EXPECT_TRUE(contains(error_of([&] { (void)read_trajectory(zero, "gt.txt"); }), "gt.txt:1:"));
}

TEST(BadMesh, CorruptFilesAreNamedNotCrashed) {
    TempDir dir("bad_mesh");
    const std::pair<const char*, std::string> cases[] = {
        {"empty.ply", ""},
        {"garbage.ply", "this is not a mesh\n"},
        {"huge_count.ply",
         "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\n"
         "property float y\nproperty float z\nend_header\n\x01\x02"},
        {"huge_faces.ply",
         "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
         "property float z\nelement face 3000000000\nproperty list uchar int vertex_indices\n"
         "end_header\n0 0 0\n"},
        {"truncated.ply",
         "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
         "property float y\nproperty float z\nelement face 1\n"
         "property list uchar int vertex_indices\nend_header\n\x01\x02\x03"},
        {"huge.off", "OFF\n2000000000 2000000000 0\n0 0 0\n"},
        {"short.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n"},
        {"bad_index.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n"},
        {"bad_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\nf -7 1 2\n"},
        {"garbage.obj", "\x01\x02\x03 v v v f f\n"},
    };
    for (const auto& [name, text] : cases) {
        write_text(dir.file(name), text);
        // Either a mesh (OpenMesh skips what it cannot use) or an error naming the file.
        const std::string path = dir.file(name);  // clang 14 cannot capture a structured binding
        const std::string e = error_of([&] { (void)read_mesh(path); });
        if (!e.empty()) {
            EXPECT_TRUE(contains(e, dir.file(name))) << name << ": " << e;
        }
    }
    // Declared counts the file cannot hold are refused before OpenMesh reserves memory.
    for (const char* name : {"huge_count.ply", "huge_faces.ply", "huge.off"}) {
        const std::string e = error_of([&] { (void)read_mesh(dir.file(name)); });
        EXPECT_TRUE(contains(e, dir.file(name)) && contains(e, "declares")) << name << ": " << e;
    }
    EXPECT_TRUE(contains(error_of([&] { (void)read_mesh(dir.file("empty.ply")); }), "empty"));
}

// Inputs the fuzzers found (tests/fuzz/corpus keeps them as seeds): each crashed, hung or hit
// undefined behaviour inside OpenMesh 9 before read_mesh checked for it.
TEST(BadMesh, FuzzerFindingsAreRefusedOrReadSafely) {
    TempDir dir("bad_mesh_fuzz");
    const std::pair<const char*, const char*> refused[] = {
        {"property_first.ply",  // SEGV in _PLYReader_::can_u_read
         "ply\nformat ascii 1.0 element vertex 1\nproperty float x\nend_header\n0\n"},
        {"version.ply",  // endless loop once the float version fails to parse
         "ply\nformat ascii \x1e.0\nelement vertex 1\nproperty float x\nend_header\n0\n"},
        {"normal_of_missing.obj",  // heap overflow: normal set on vertex 4 of 3
         "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 4//1\n"},
        {"bad_vertex.obj", "v 1 01/\nv 0 0 0\nv 0 1 0\nf 1 2 3\n"},
    };
    for (const auto& [name, text] : refused) {
        write_text(dir.file(name), text);
        const std::string path = dir.file(name);  // clang 14 cannot capture a structured binding
        const std::string e = error_of([&] { (void)read_mesh(path); });
        EXPECT_TRUE(contains(e, dir.file(name))) << name << ": " << e;
    }
    // Float colours outside [0, 1] (undefined behaviour in OpenMesh's cast) are clamped.
    write_text(dir.file("bright.obj"), "v 0 0 0 2 -1 0.5\nv 1 0 0 0 0 0\nv 0 1 0 1 1 1\nf 1 2 3\n");
    const TriMesh mesh = read_mesh(dir.file("bright.obj"));
    ASSERT_EQ(mesh.n_vertices(), 3u);
    ASSERT_EQ(mesh.n_faces(), 1u);
    const std::string missing = error_of([&] { (void)read_mesh(dir.file("none.ply")); });
    EXPECT_TRUE(contains(missing, "none.ply")) << missing;
}
