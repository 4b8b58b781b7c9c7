// Image and video files through the media plugin: loaded at the first file, not before; images
// round-trip; unreadable and unwritable files are told apart.
#include "physics/media.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <sstream>
#include <stdexcept>
#include <string>

namespace thorgrasp::physics {
namespace {

namespace fs = std::filesystem;

// Whether a shared object whose file name contains `name` is mapped into this process
bool mapped(const std::string& name) {
  std::ifstream maps("/proc/self/maps");
  std::stringstream text;
  text << maps.rdbuf();
  return text.str().find(name) != std::string::npos;
}

fs::path fresh_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("thorgrasp_media_test_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// First in the file: the process has read no image yet
TEST(Media, TheCodecsAreLoadedAtTheFirstImageFileAndNotBefore) {
  EXPECT_FALSE(mapped("libthorgrasp_media")) << "loaded before any file";
  EXPECT_FALSE(mapped("libopencv_imgcodecs"));
  EXPECT_FALSE(mapped("libavcodec"));

  const fs::path file = fresh_dir("round_trip") / "gradient.png";
  cv::Mat image(37, 53, CV_8UC3);
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) image.at<cv::Vec3b>(y, x) = cv::Vec3b(uchar(4 * x), uchar(6 * y), uchar(x * y % 256));
  }
  write_image(file, image);
  const cv::Mat back = read_image(file);
  ASSERT_EQ(back.size(), image.size());
  ASSERT_EQ(back.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(back, image, cv::NORM_INF), 0.0) << "PNG is lossless";

  EXPECT_TRUE(mapped("libthorgrasp_media"));
  EXPECT_TRUE(mapped("libopencv_imgcodecs"));
  EXPECT_EQ(media_plugin_file().filename(), "libthorgrasp_media.so");
}

TEST(Media, AnUnreadableImageIsEmptyAndAnUnwritableOneAnErrorNamingIt) {
  const fs::path dir = fresh_dir("errors");
  EXPECT_TRUE(read_image(dir / "missing.png").empty());
  std::ofstream(dir / "not_an_image.png") << "plain text";
  EXPECT_TRUE(read_image(dir / "not_an_image.png").empty());

  const cv::Mat image(4, 4, CV_8UC3, cv::Scalar(1, 2, 3));
  const fs::path unwritable = dir / "no_such_folder" / "x.png";
  try {
    write_image(unwritable, image);
    FAIL() << "wrote into a folder that does not exist";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(unwritable.string()), std::string::npos) << e.what();
  }
  EXPECT_THROW(write_image(dir / "x.unknown_extension", image), std::runtime_error);
}

TEST(Media, AVideoThatCannotBeOpenedIsAnErrorNamingItsFile) {
  const fs::path file = fresh_dir("video") / "tiny.mp4";
  try {
    open_video(file, 30.0, cv::Size(1, 1), {});
    FAIL() << "opened a 1 x 1 video";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
  }
  auto encoder = open_video(file, 30.0, cv::Size(32, 24), {});
  encoder->write(cv::Mat(24, 32, CV_8UC3, cv::Scalar(10, 200, 30)));
  encoder->close();
  EXPECT_GT(fs::file_size(file), 0u);
}

}  // namespace
}  // namespace thorgrasp::physics
