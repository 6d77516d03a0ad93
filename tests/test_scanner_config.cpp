// The scan's configuration: one depth range, written into every stage and refused where a stage
// sets its own; the one serialisation (field counts, nested keys, the first difference) that the
// checkpoint fingerprint and report.json use.
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "scanner/config_json.hpp"
#include "scanner/scanner.hpp"
#include "test_cameras.hpp"

using namespace vscan;
using namespace vscan::scanner;

namespace {

Intrinsics small_camera() { return test_util::pinhole(80, 60, 100); }

struct Inner {
    int a = 1;
    float b = 2;
};
struct Outer {
    int x = 0;
    std::vector<int> v = {1, 2, 3};
    Inner inner;
    bool flag = false;
    double d = 0;
};

TEST(ScannerConfig, FieldCountCountsFieldsNotTheirElements) {
    EXPECT_EQ(field_count<Inner>(), 2u);
    EXPECT_EQ(field_count<Outer>(), 5u);  // the vector and the nested struct count once each
    EXPECT_EQ(field_count<RecoveryConfig>(), 4u);
}

TEST(ScannerConfig, DepthRangeIsWrittenIntoEveryStage) {
    ScanConfig c;
    c.min_depth = 0.3f;
    c.max_depth = 3.0f;
    const Scanner s(small_camera(), c);
    EXPECT_EQ(s.config().volume.min_depth, 0.3f);
    EXPECT_EQ(s.config().volume.max_depth, 3.0f);
    EXPECT_EQ(s.config().preprocess.min_depth, 0.3f);
    EXPECT_EQ(s.config().preprocess.max_depth, 3.0f);
    EXPECT_EQ(s.config().surfels.min_depth, 0.3f);
    EXPECT_EQ(s.config().surfels.max_depth, 3.0f);
    EXPECT_EQ(s.config().raycast.min_depth, 0.3f);
    // The raycast's far end is a ray length, not the sensor's range: untouched.
    EXPECT_EQ(s.config().raycast.max_depth, raycast::RaycastConfig{}.max_depth);

    // A stage's copy set to the same value is accepted.
    c.volume.max_depth = 3.0f;
    EXPECT_NO_THROW((void)Scanner(small_camera(), c));
}

TEST(ScannerConfig, AStageWithItsOwnDepthRangeIsRefused) {
    ScanConfig c;
    c.volume.max_depth = 3.0f;  // the scan's range is still [0.2, 4]
    try {
        (void)Scanner(small_camera(), c);
        FAIL() << "a second depth range was accepted";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("volume.max_depth"), std::string::npos) << e.what();
    }
    ScanConfig p;
    p.preprocess.min_depth = 0.5f;
    EXPECT_THROW((void)Scanner(small_camera(), p), std::invalid_argument);
    ScanConfig empty;
    empty.min_depth = 2.0f;
    empty.max_depth = 1.0f;
    EXPECT_THROW((void)Scanner(small_camera(), empty), std::invalid_argument);
}

TEST(ScannerConfig, JsonHoldsEveryNestedSetting) {
    ScanConfig c;
    c.map = MapKind::kSurfels;
    c.gates.max_rmse = 0.02;
    const nlohmann::json j = to_json(c);
    EXPECT_EQ(j.at("map"), "surfels");
    EXPECT_EQ(j.at("max_depth").get<float>(), 4.0f);
    EXPECT_EQ(j.at("icp").at("iterations"), nlohmann::json({0, 6, 4}));
    EXPECT_EQ(j.at("icp").at("color_weight").get<float>(), 15.0f);
    EXPECT_EQ(j.at("gates").at("max_rmse").get<double>(), 0.02);
    EXPECT_EQ(j.at("recovery").at("iterations"), nlohmann::json({0, 15, 30}));
    EXPECT_EQ(j.at("raycast").at("level").get<int>(), 1);
    EXPECT_EQ(j.at("surfels").size(), field_count<SurfelConfig>());
    EXPECT_EQ(j.at("preprocess").size(), field_count<PreprocessConfig>());
    EXPECT_EQ(j.size(), field_count<ScanConfig>());
}

TEST(ScannerConfig, FirstDifferenceNamesTheNestedKey) {
    const nlohmann::json a = {{"x", 1}, {"c", {{"icp", {{"w", 15}, {"it", {0, 6, 4}}}}}}};
    nlohmann::json b = a;
    EXPECT_EQ(first_difference(a, b), "");
    b["c"]["icp"]["w"] = 0;
    EXPECT_EQ(first_difference(a, b), "c.icp.w");
    b = a;
    b["c"]["icp"]["it"] = {0, 6, 5};
    EXPECT_EQ(first_difference(a, b), "c.icp.it");
    b = a;
    b["c"]["new"] = true;  // a key only one side has
    EXPECT_EQ(first_difference(a, b), "c.new");
    EXPECT_EQ(first_difference(b, a), "c.new");
}

}  // namespace
