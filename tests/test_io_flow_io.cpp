// Middlebury .flo files: a round trip keeps every vector (unknown ones as unknown), and
// truncated, foreign or missing files are refused.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string>

#include "io/flow_io.hpp"

namespace {

using namespace vscan;
namespace fs = std::filesystem;

TEST(FlowIo, FloRoundTrip) {
    Image<Eigen::Vector2f> flow(7, 5, Eigen::Vector2f::Zero());
    for (size_t i = 0; i < flow.size(); ++i)
        flow.data[i] = Eigen::Vector2f(0.25f * float(i) - 3.0f, -1.5f * float(i % 3));
    flow(3, 2) = Eigen::Vector2f::Constant(std::numeric_limits<float>::quiet_NaN());
    const fs::path path = fs::temp_directory_path() / "vscan_test_io_flow_io.flo";
    write_flo(path.string(), flow);
    EXPECT_EQ(fs::file_size(path), 12u + 7u * 5u * 8u);
    {
        std::ifstream in(path, std::ios::binary);
        char tag[4];
        in.read(tag, 4);
        EXPECT_EQ(std::string(tag, 4), "PIEH");  // 202021.25 as a little-endian float
    }
    const Image<Eigen::Vector2f> back = read_flo(path.string());
    ASSERT_EQ(back.width, 7);
    ASSERT_EQ(back.height, 5);
    for (size_t i = 0; i < flow.size(); ++i) {
        if (!flow.data[i].allFinite()) {
            EXPECT_FALSE(back.data[i].allFinite());
            continue;
        }
        EXPECT_EQ(back.data[i], flow.data[i]) << i;
    }
    // A truncated file and a file of another kind are refused.
    fs::resize_file(path, 40);
    EXPECT_THROW((void)read_flo(path.string()), std::runtime_error);
    {
        std::ofstream out(path, std::ios::binary);
        out << "not a flow file";
    }
    EXPECT_THROW((void)read_flo(path.string()), std::runtime_error);
    fs::remove(path);
    EXPECT_THROW((void)read_flo(path.string()), std::runtime_error);
}

}  // namespace
