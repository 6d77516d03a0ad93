#include <gtest/gtest.h>

#include <cmath>

#include "io/camera.hpp"

using namespace vscan;

namespace {

void expect_preset(const char* name, double fx, double fy, double cx, double cy) {
    const auto k = camera_preset(name);
    ASSERT_TRUE(k) << name;
    EXPECT_DOUBLE_EQ(k->fx, fx) << name;
    EXPECT_DOUBLE_EQ(k->fy, fy) << name;
    EXPECT_DOUBLE_EQ(k->cx, cx) << name;
    EXPECT_DOUBLE_EQ(k->cy, cy) << name;
    EXPECT_EQ(k->width, 640) << name;
    EXPECT_EQ(k->height, 480) << name;
    EXPECT_TRUE(k->unmirrored().is_valid()) << name;
}

/// The message of the std::invalid_argument parse_intrinsics throws ("" if none).
std::string parse_error(const std::string& text) {
    try {
        (void)parse_intrinsics(text);
    } catch (const std::invalid_argument& e) {
        return e.what();
    }
    return "";
}

}  // namespace

TEST(Camera, Presets) {
    expect_preset("tum-fr1", 517.3, 516.5, 318.6, 255.3);
    expect_preset("tum-fr2", 520.9, 521.0, 325.1, 249.7);
    expect_preset("tum-fr3", 535.4, 539.2, 320.1, 247.6);
    expect_preset("icl-nuim", 481.20, -480.0, 319.5, 239.5);
    expect_preset("ros-default", 525, 525, 319.5, 239.5);
    expect_preset("7scenes", 585, 585, 320, 240);
    EXPECT_FALSE(camera_preset("tum-fr4"));
    EXPECT_FALSE(camera_preset(""));
    for (const char* n : {"tum-fr1", "tum-fr2", "tum-fr3", "icl-nuim", "ros-default"})
        EXPECT_TRUE(camera_color_registered(n)) << n;
    EXPECT_FALSE(camera_color_registered("7scenes"));
    EXPECT_FALSE(camera_color_registered(" 7Scenes "));
    EXPECT_TRUE(camera_color_registered("custom"));
}

TEST(Camera, PresetNamesListsAll) {
    const std::string names = camera_preset_names();
    for (const char* n : {"tum-fr1", "tum-fr2", "tum-fr3", "icl-nuim", "ros-default", "7scenes"}) {
        EXPECT_NE(names.find(n), std::string::npos) << n;
    }
}

TEST(Camera, DetectFromDirectoryName) {
    EXPECT_EQ(detect_camera_preset("/data/rgbd_dataset_freiburg1_xyz"), "tum-fr1");
    EXPECT_EQ(detect_camera_preset("/data/rgbd_dataset_freiburg2_desk/"), "tum-fr2");
    EXPECT_EQ(detect_camera_preset("rgbd_dataset_freiburg3_long_office_household"), "tum-fr3");
    EXPECT_EQ(detect_camera_preset("/shared/data/tum_fr1_rpy_part1"), "tum-fr1");
    EXPECT_EQ(detect_camera_preset("/shared/data/sevenscenes_redkitchen"), "7scenes");
    // Only the basename counts, and "fr1" must be a whole token.
    EXPECT_FALSE(detect_camera_preset("/data/rgbd_dataset_freiburg1_xyz/depth"));
    EXPECT_FALSE(detect_camera_preset("/data/fr10_sequence"));
    EXPECT_FALSE(detect_camera_preset("/data/my_scan"));
    EXPECT_FALSE(detect_camera_preset(""));
}

TEST(Camera, ParseIntrinsics) {
    const Intrinsics k = parse_intrinsics("525,525.5, 319.5 ,239.5", 320, 240);
    EXPECT_DOUBLE_EQ(k.fx, 525);
    EXPECT_DOUBLE_EQ(k.fy, 525.5);
    EXPECT_DOUBLE_EQ(k.cx, 319.5);
    EXPECT_DOUBLE_EQ(k.cy, 239.5);
    EXPECT_EQ(k.width, 320);
    EXPECT_EQ(k.height, 240);
    const Intrinsics d = parse_intrinsics("1e3,1e3,-5,0");
    EXPECT_DOUBLE_EQ(d.fx, 1000);
    EXPECT_DOUBLE_EQ(d.cx, -5);
    EXPECT_EQ(d.width, 640);
    EXPECT_EQ(d.height, 480);
}

TEST(Camera, ParseIntrinsicsErrorsNameTheValue) {
    EXPECT_NE(parse_error("525,abc,319.5,239.5").find("'abc'"), std::string::npos);
    EXPECT_NE(parse_error("525,525,319.5,239.5x").find("'239.5x'"), std::string::npos);
    EXPECT_NE(parse_error("nan,525,319.5,239.5").find("'nan'"), std::string::npos);
    EXPECT_NE(parse_error("inf,525,319.5,239.5").find("'inf'"), std::string::npos);
    EXPECT_NE(parse_error("0,525,319.5,239.5").find("positive"), std::string::npos);
    EXPECT_NE(parse_error("525,0,319.5,239.5").find("non-zero"), std::string::npos);
    // A negative focal length is a camera with that axis flipped (ICL-NUIM's fy).
    const Intrinsics m = parse_intrinsics("525,-525,319.5,239.5");
    EXPECT_EQ(m.axis_signs(), Eigen::Vector3d(1, -1, 1));
    EXPECT_TRUE(m.unmirrored().is_valid());
    EXPECT_EQ(m.unmirrored().fy, 525.0);
    EXPECT_NE(parse_error("525,525,319.5").find("4"), std::string::npos);
    EXPECT_NE(parse_error("525,525,319.5,239.5,1").find("4"), std::string::npos);
    EXPECT_NE(parse_error("525,,319.5,239.5").find("not a number"), std::string::npos);
    EXPECT_NE(parse_error("").find("not a number"), std::string::npos);
    EXPECT_THROW((void)parse_intrinsics("525,525,319.5,239.5", 0, 480), std::invalid_argument);
}

TEST(Camera, LevelHalvesWithPixelCentres) {
    const Intrinsics k = *camera_preset("ros-default");
    const Intrinsics k1 = k.level(1);
    EXPECT_DOUBLE_EQ(k1.fx, 262.5);
    EXPECT_DOUBLE_EQ(k1.cx, (319.5 + 0.5) * 0.5 - 0.5);
    EXPECT_EQ(k1.width, 320);
}
