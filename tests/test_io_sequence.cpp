#include <gtest/gtest.h>

#include "tests/temp_dir.hpp"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "io/image_io.hpp"
#include "io/sequence.hpp"

namespace fs = std::filesystem;
using namespace vscan;

namespace {

constexpr int kWidth = 40, kHeight = 30;

using vscan::test_util::TempDir;

Intrinsics small_camera() { return parse_intrinsics("50,50,19.5,14.5", kWidth, kHeight); }

/// Depth of frame k at pixel (u, v): smooth, with one invalid pixel per row.
float depth_at(int k, int u, int v) {
    return u == v ? 0.0f : 0.5f + 0.0137f * u + 0.031f * v + 0.1f * k;
}
Rgb8 color_at(int k, int u, int v) { return Rgb8(uint8_t(6 * u), uint8_t(8 * v), uint8_t(50 * k)); }

double stamp(int k) { return 1305031229.5 + k / 30.0; }

/// Writes `frames` frames of the pattern above with TumSequenceWriter.
void write_sequence(const std::string& dir, int frames, bool with_groundtruth = true) {
    TumSequenceWriter writer(dir, 5000.0);
    Trajectory gt;
    for (int k = 0; k < frames; ++k) {
        DepthImage depth(kWidth, kHeight);
        ColorImage color(kWidth, kHeight, Rgb8::Zero());
        for (int v = 0; v < kHeight; ++v)
            for (int u = 0; u < kWidth; ++u) {
                depth(u, v) = depth_at(k, u, v);
                color(u, v) = color_at(k, u, v);
            }
        writer.write_frame(stamp(k), depth, color);
        StampedPose pose;
        pose.timestamp = stamp(k);
        pose.T_world_camera.translation() = Eigen::Vector3d(0.1 * k, 0, 0);
        gt.push_back(pose);
    }
    writer.finish(with_groundtruth ? gt : Trajectory{});
}

SequenceOptions small_options() {
    SequenceOptions options;
    options.intrinsics = small_camera();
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

void write_text(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

}  // namespace

TEST(TumSequence, ReadsWhatTheWriterWrote) {
    TempDir dir("seq_roundtrip");
    write_sequence(dir.path.string(), 3);
    const TumSequence seq(dir.path.string(), small_options());
    ASSERT_EQ(seq.size(), 3u);
    EXPECT_EQ(seq.camera_name(), "custom");
    EXPECT_EQ(seq.groundtruth().size(), 3u);
    EXPECT_NEAR(seq.groundtruth()[2].T_world_camera.translation().x(), 0.2, 1e-9);
    for (int k = 0; k < 3; ++k) {
        const Frame frame = seq.load(size_t(k));
        EXPECT_EQ(frame.index, k);
        EXPECT_NEAR(frame.timestamp, stamp(k), 1e-6);
        ASSERT_EQ(frame.depth.width, kWidth);
        ASSERT_EQ(frame.depth.height, kHeight);
        ASSERT_EQ(frame.color.width, kWidth);
        for (int v = 0; v < kHeight; ++v)
            for (int u = 0; u < kWidth; ++u) {
                // Quantised to 1/5000 m and rounded: error at most half a unit.
                EXPECT_NEAR(frame.depth(u, v), depth_at(k, u, v), 0.5 / 5000 + 1e-6);
                EXPECT_EQ(frame.color(u, v), color_at(k, u, v));
            }
    }
}

TEST(TumSequence, WriterListsLookLikeTum) {
    TempDir dir("seq_lists");
    write_sequence(dir.path.string(), 2);
    std::ifstream in(dir.file("rgb.txt"));
    std::string first, line;
    std::getline(in, first);
    EXPECT_EQ(first, "# color images");
    while (std::getline(in, line) && line[0] == '#') {
    }
    EXPECT_EQ(line, "1305031229.500000 rgb/1305031229.500000.png");
    EXPECT_TRUE(fs::exists(dir.file("depth/1305031229.500000.png")));
}

TEST(TumSequence, RawDepthInvalidValues) {
    Image<uint16_t> raw(3, 1);
    raw.data = {0, 65535, 5000};
    const DepthImage depth = depth_from_raw(raw, 5000.0);
    EXPECT_EQ(depth.data[0], 0.0f);
    EXPECT_EQ(depth.data[1], 0.0f);
    EXPECT_FLOAT_EQ(depth.data[2], 1.0f);
    DepthImage out(4, 1);
    out.data = {std::nanf(""), -1.0f, 20.0f, 0.25f};
    const Image<uint16_t> units = depth_to_raw(out, 5000.0);
    EXPECT_EQ(units.data, (std::vector<uint16_t>{0, 0, 0, 1250}));
}

TEST(TumSequence, Depth65535ReadsAsInvalid) {
    TempDir dir("seq_65535");
    write_sequence(dir.path.string(), 1);
    const std::string depth_file = dir.file("depth/1305031229.500000.png");
    Image<uint16_t> raw = read_png16(depth_file);
    raw(5, 7) = 65535;
    raw(6, 7) = 1000;
    write_png16(depth_file, raw);
    SequenceOptions options = small_options();
    options.depth_scale = 1000.0;  // 7-Scenes: millimetres
    const Frame frame = TumSequence(dir.path.string(), options).load(0);
    EXPECT_EQ(frame.depth(5, 7), 0.0f);
    EXPECT_FLOAT_EQ(frame.depth(6, 7), 1.0f);
    EXPECT_EQ(frame.depth(3, 3), 0.0f);
}

TEST(TumSequence, AssociatesRgbAndDepthLists) {
    TempDir dir("seq_associate");
    write_sequence(dir.path.string(), 3);
    // rgb stamps jittered and out of order, one extra rgb frame with no depth partner, and a
    // depth frame (k = 2) whose nearest rgb is too far away.
    write_text(dir.file("rgb.txt"),
               "# color images\n"
               "1305031229.540000 rgb/1305031229.533333.png\n"
               "1305031229.505000 rgb/1305031229.500000.png\n"
               "1305031229.700000 rgb/1305031229.566667.png\n"
               "1305031229.900000 rgb/1305031229.566667.png\n");
    const TumSequence seq(dir.path.string(), small_options());
    ASSERT_EQ(seq.size(), 2u);
    EXPECT_EQ(seq.entries()[0].rgb_path, "rgb/1305031229.500000.png");
    EXPECT_EQ(seq.entries()[0].depth_path, "depth/1305031229.500000.png");
    EXPECT_NEAR(seq.entries()[0].rgb_timestamp, 1305031229.505, 1e-6);
    EXPECT_EQ(seq.entries()[1].depth_path, "depth/1305031229.533333.png");
    EXPECT_NEAR(seq.load(1).timestamp, stamp(1), 1e-6);
}

TEST(TumSequence, PrefersAssociationsFile) {
    TempDir dir("seq_associations_txt");
    write_sequence(dir.path.string(), 3);
    write_text(dir.file("associations.txt"),
               "1305031229.566667 rgb/1305031229.566667.png 1305031229.566667 "
               "depth/1305031229.566667.png\n"
               "1305031229.500000 rgb/1305031229.500000.png 1305031229.500000 "
               "depth/1305031229.500000.png\n");
    const TumSequence seq(dir.path.string(), small_options());
    ASSERT_EQ(seq.size(), 2u);
    EXPECT_EQ(seq.entries()[0].depth_path, "depth/1305031229.566667.png");
    const Frame frame = seq.load(0);
    EXPECT_NEAR(frame.depth(10, 3), depth_at(2, 10, 3), 0.5 / 5000 + 1e-6);
    // Columns written as "depth rgb" (associate.py depth.txt rgb.txt) are recognised.
    write_text(dir.file("associations.txt"),
               "1305031229.500000 depth/1305031229.500000.png 1305031229.500000 "
               "rgb/1305031229.500000.png\n");
    const TumSequence swapped(dir.path.string(), small_options());
    EXPECT_EQ(swapped.entries()[0].rgb_path, "rgb/1305031229.500000.png");
}

TEST(TumSequence, FrameRange) {
    TempDir dir("seq_range");
    write_sequence(dir.path.string(), 5);
    SequenceOptions options = small_options();
    options.first_frame = 1;
    options.max_frames = 2;
    const TumSequence seq(dir.path.string(), options);
    ASSERT_EQ(seq.size(), 2u);
    EXPECT_NEAR(seq.entries()[0].depth_timestamp, stamp(1), 1e-6);
    EXPECT_NEAR(seq.entries()[1].depth_timestamp, stamp(2), 1e-6);
    options.first_frame = 5;
    EXPECT_THROW(TumSequence(dir.path.string(), options), std::invalid_argument);
}

TEST(TumSequence, CameraSelection) {
    TempDir dir("seq_camera");
    write_sequence(dir.path.string(), 1);
    SequenceOptions options;
    EXPECT_EQ(TumSequence(dir.path.string(), options).camera_name(), "tum-fr1 (default)");
    EXPECT_DOUBLE_EQ(TumSequence(dir.path.string(), options).intrinsics().fx, 517.3);
    options.camera = "ros-default";
    EXPECT_DOUBLE_EQ(TumSequence(dir.path.string(), options).intrinsics().fx, 525.0);
    options.camera = "kinect-v9";
    const std::string message = error_of([&] { TumSequence s(dir.path.string(), options); });
    EXPECT_NE(message.find("kinect-v9"), std::string::npos);
    EXPECT_NE(message.find("tum-fr2"), std::string::npos);  // lists the known presets
    EXPECT_THROW(TumSequence(dir.path.string(), options), std::invalid_argument);

    const fs::path named = dir.path / "rgbd_dataset_freiburg3_test";
    write_sequence(named.string(), 1);
    const TumSequence fr3(named.string());
    EXPECT_EQ(fr3.camera_name(), "tum-fr3 (detected)");
    EXPECT_DOUBLE_EQ(fr3.intrinsics().fx, 535.4);
    EXPECT_TRUE(fr3.color_registered());

    // 7-Scenes' colour is not registered to its depth, by name or by detection.
    options.camera = "7scenes";
    EXPECT_FALSE(TumSequence(dir.path.string(), options).color_registered());
    const fs::path seven = dir.path / "sevenscenes_chess";
    write_sequence(seven.string(), 1);
    EXPECT_FALSE(TumSequence(seven.string()).color_registered());
    options.camera.clear();
    options.intrinsics = parse_intrinsics("585,585,320,240");
    EXPECT_TRUE(TumSequence(seven.string(), options).color_registered());  // custom: as given
}

TEST(TumSequence, WrongImageSizeNamesFileAndSizes) {
    TempDir dir("seq_size");
    write_sequence(dir.path.string(), 1);
    const TumSequence seq(dir.path.string());  // default camera: 640x480
    const std::string message = error_of([&] { (void)seq.load(0); });
    EXPECT_NE(message.find("1305031229.500000.png"), std::string::npos) << message;
    EXPECT_NE(message.find("40x30"), std::string::npos) << message;
    EXPECT_NE(message.find("640x480"), std::string::npos) << message;
}

TEST(TumSequence, ErrorsNameDirectoryFileAndLine) {
    TempDir dir("seq_errors");
    const std::string missing = dir.file("nope");
    EXPECT_NE(error_of([&] { TumSequence s(missing); }).find(missing), std::string::npos);

    const std::string empty = dir.file("empty");
    fs::create_directories(empty);
    EXPECT_NE(error_of([&] { TumSequence s(empty); }).find(empty), std::string::npos);

    write_sequence(dir.path.string(), 2);
    write_text(dir.file("depth.txt"),
               "# depth maps\n1305031229.500000 depth/1305031229.500000.png\nbogus line here\n");
    const std::string garbage =
        error_of([&] { TumSequence s(dir.path.string(), small_options()); });
    EXPECT_NE(garbage.find(dir.file("depth.txt") + ":3"), std::string::npos) << garbage;

    write_text(dir.file("depth.txt"), "# depth maps\n1e99x depth/a.png\n");
    const std::string stamp_error =
        error_of([&] { TumSequence s(dir.path.string(), small_options()); });
    EXPECT_NE(stamp_error.find(dir.file("depth.txt") + ":2"), std::string::npos) << stamp_error;

    // No rgb stamp within 0.02 s of any depth stamp.
    write_text(dir.file("depth.txt"), "100.0 depth/1305031229.500000.png\n");
    const std::string none = error_of([&] { TumSequence s(dir.path.string(), small_options()); });
    EXPECT_NE(none.find("no frames"), std::string::npos) << none;

    write_text(dir.file("depth.txt"), "1305031229.500000 depth/1305031229.500000.png\n");
    fs::remove(dir.file("rgb/1305031229.500000.png"));
    const TumSequence seq(dir.path.string(), small_options());
    const std::string missing_png = error_of([&] { (void)seq.load(0); });
    EXPECT_NE(missing_png.find(dir.file("rgb/1305031229.500000.png")), std::string::npos)
        << missing_png;

    write_text(dir.file("groundtruth.txt"), "1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0\n");
    const std::string gt = error_of([&] { TumSequence s(dir.path.string(), small_options()); });
    EXPECT_NE(gt.find(dir.file("groundtruth.txt") + ":2"), std::string::npos) << gt;
}

TEST(Prefetcher, YieldsAllFramesInOrderAndReportsCorruptPng) {
    TempDir dir("prefetch");
    write_sequence(dir.path.string(), 6);
    std::ofstream(dir.file("depth/1305031229.566667.png"), std::ios::trunc) << "not a png";
    const TumSequence seq(dir.path.string(), small_options());
    Prefetcher prefetcher(seq, 2);
    size_t count = 0;
    while (auto item = prefetcher.next()) {
        EXPECT_EQ(item->index, count);
        if (count == 2) {
            EXPECT_FALSE(item->frame);
            EXPECT_NE(item->error.find("1305031229.566667.png"), std::string::npos) << item->error;
        } else {
            ASSERT_TRUE(item->frame) << item->error;
            EXPECT_EQ(item->frame->index, int(count));
            EXPECT_NEAR(item->frame->depth(1, 0), depth_at(int(count), 1, 0), 0.5 / 5000 + 1e-6);
        }
        ++count;
    }
    EXPECT_EQ(count, 6u);
    EXPECT_FALSE(prefetcher.next());
}

TEST(Prefetcher, StopsCleanlyWhenConsumerStopsEarly) {
    TempDir dir("prefetch_stop");
    write_sequence(dir.path.string(), 6);
    const TumSequence seq(dir.path.string(), small_options());
    {
        Prefetcher untouched(seq, 1);  // destroyed while the worker waits on a full queue
    }
    Prefetcher prefetcher(seq, 1);
    ASSERT_TRUE(prefetcher.next());
    prefetcher.stop();
    EXPECT_FALSE(prefetcher.next());
    prefetcher.stop();  // idempotent
}

TEST(RealData, TumFr1RpyWhenPresent) {
    const fs::path dir = fs::path(VSCAN_SHARED_DATA) / "tum_fr1_rpy_part1";
    if (!fs::exists(dir / "associations.txt")) GTEST_SKIP() << "no " << dir;
    const TumSequence seq(dir.string());
    EXPECT_EQ(seq.size(), 100u);
    EXPECT_EQ(seq.camera_name(), "tum-fr1 (detected)");
    EXPECT_EQ(seq.groundtruth().size(), 371u);
    Prefetcher prefetcher(seq);
    for (int k = 0; k < 3; ++k) {
        const auto item = prefetcher.next();
        ASSERT_TRUE(item && item->frame) << (item ? item->error : "end");
        const Frame& f = *item->frame;
        EXPECT_EQ(f.depth.width, 640);
        EXPECT_EQ(f.color.height, 480);
        size_t valid = 0;
        float lo = 1e9f, hi = 0;
        for (float d : f.depth.data) {
            if (d <= 0) continue;
            ++valid;
            lo = std::min(lo, d);
            hi = std::max(hi, d);
        }
        EXPECT_GT(valid, f.depth.size() / 2);
        EXPECT_GT(lo, 0.3f);
        EXPECT_LT(hi, 10.0f);
    }
}

TEST(RealData, SevenScenesWhenPresent) {
    const fs::path dir = fs::path(VSCAN_SHARED_DATA) / "sevenscenes_redkitchen";
    if (!fs::exists(dir / "associations.txt")) GTEST_SKIP() << "no " << dir;
    SequenceOptions options;
    options.depth_scale = 1000.0;
    const TumSequence seq(dir.string(), options);
    EXPECT_EQ(seq.size(), 300u);
    EXPECT_EQ(seq.camera_name(), "7scenes (detected)");
    EXPECT_EQ(seq.groundtruth().size(), 300u);
    const Frame f = seq.load(0);
    float hi = 0;
    for (float d : f.depth.data) hi = std::max(hi, d);
    EXPECT_GT(hi, 0.5f);
    EXPECT_LT(hi, 10.0f);
    EXPECT_EQ(f.color.width, 640);
    // Frame 33 holds 46 raw 65535 pixels (7-Scenes' "no measurement"), the first at (553, 391).
    const std::string raw_path = (dir / seq.entries()[33].depth_path).string();
    ASSERT_EQ(read_png16(raw_path)(553, 391), 65535);
    const Frame f33 = seq.load(33);
    EXPECT_EQ(f33.depth(553, 391), 0.0f);
    for (float d : f33.depth.data) EXPECT_LT(d, 10.0f);  // 65535 mm would read as 65.5 m
}
