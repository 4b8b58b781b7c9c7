// The MP4 writer: every frame comes back, in order, with its colours (within the codec's error),
// at the size written (an odd side one pixel shorter), and a path it cannot write is an error
// naming the file.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>
#include <stdexcept>
#include <string>

#include "app/video.hpp"

namespace thorgrasp::app {
namespace {

// Frame k: left half one colour, right half another, both changing with k, so that a wrong
// channel order, a frame lost or frames out of order all show.
cv::Mat test_frame(cv::Size size, int k) {
  cv::Mat frame(size, CV_8UC3);
  frame.colRange(0, size.width / 2).setTo(cv::Scalar(40 + 10 * k, 200, 60));                   // B, G, R
  frame.colRange(size.width / 2, size.width).setTo(cv::Scalar(220, 30 + 10 * k, 120));
  return frame;
}

std::filesystem::path temp_file(const std::string& name) {
  return std::filesystem::temp_directory_path() / ("thorgrasp_video_writer_test_" + name);
}

TEST(VideoWriter, EveryFrameComesBackInOrderWithItsColours) {
  const std::filesystem::path file = temp_file("frames.mp4");
  const cv::Size size(320, 240);
  const int frames = 12;
  {
    VideoWriter writer(file, 30.0, size);
    for (int k = 0; k < frames; ++k) writer.write(test_frame(size, k));
    EXPECT_EQ(writer.frames(), frames);
    writer.close();
    EXPECT_THROW(writer.write(test_frame(size, 0)), std::logic_error);
  }
  cv::VideoCapture video(file.string(), cv::CAP_FFMPEG);
  ASSERT_TRUE(video.isOpened());
  EXPECT_EQ(static_cast<int>(video.get(cv::CAP_PROP_FRAME_WIDTH)), size.width);
  EXPECT_EQ(static_cast<int>(video.get(cv::CAP_PROP_FRAME_HEIGHT)), size.height);
  EXPECT_NEAR(video.get(cv::CAP_PROP_FPS), 30.0, 1e-6);
  int read = 0;
  cv::Mat frame;
  while (video.read(frame)) {
    const cv::Mat expected = test_frame(size, read);
    // Away from the colour edge (4:2:0 halves the chroma resolution), each channel within 6 of 255.
    for (const cv::Rect region : {cv::Rect(20, 20, 100, 200), cv::Rect(200, 20, 100, 200)}) {
      const cv::Scalar got = cv::mean(frame(region)), want = cv::mean(expected(region));
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], want[c], 6.0) << "frame " << read << " channel " << c;
    }
    ++read;
  }
  EXPECT_EQ(read, frames);
  std::filesystem::remove(file);
}

TEST(VideoWriter, AnOddSizeIsWrittenOnePixelShorter) {
  const std::filesystem::path file = temp_file("odd.mp4");
  const cv::Size size(321, 241);
  {
    VideoWriter writer(file, 30.0, size);
    for (int k = 0; k < 3; ++k) writer.write(test_frame(size, k));
  }
  cv::VideoCapture video(file.string(), cv::CAP_FFMPEG);
  ASSERT_TRUE(video.isOpened());
  EXPECT_EQ(static_cast<int>(video.get(cv::CAP_PROP_FRAME_WIDTH)), 320);
  EXPECT_EQ(static_cast<int>(video.get(cv::CAP_PROP_FRAME_HEIGHT)), 240);
  std::filesystem::remove(file);
}

TEST(VideoWriter, AFileThatCannotBeWrittenIsAnErrorNamingIt) {
  const std::filesystem::path dir = temp_file("not_a_directory");
  { std::ofstream(dir.string()) << "a file"; }
  const std::filesystem::path file = dir / "episode.mp4";   // below a regular file
  try {
    VideoWriter writer(file, 30.0, cv::Size(64, 48));
    ADD_FAILURE() << "opened " << file;
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
  }
  std::filesystem::remove(dir);
}

}  // namespace
}  // namespace thorgrasp::app
