// The MP4 writer: the media plugin's encoder (physics/media.hpp) with the episode's settings.
#include <cstdio>
#include <stdexcept>
#include <string>

#include "app/video.hpp"
#include "physics/media.hpp"

namespace thorgrasp::app {

VideoWriter::VideoWriter(const std::filesystem::path& file, double fps, cv::Size size, const VideoSettings& settings)
    : size_(size),
      encoder_(physics::open_video(file, fps, size, settings)),
      codec_(encoder_->codec()) {}

VideoWriter::VideoWriter(VideoWriter&&) noexcept = default;
VideoWriter& VideoWriter::operator=(VideoWriter&&) noexcept = default;

VideoWriter::~VideoWriter() {
  try {
    close();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());  // a destructor cannot throw; the file is incomplete
  }
}

void VideoWriter::close() {
  if (encoder_) encoder_->close();
}

void VideoWriter::write(const cv::Mat& bgr) {
  if (!encoder_) throw std::logic_error("VideoWriter::write: moved from");
  encoder_->write(bgr);  // refuses a closed file and a frame of another size or type
  ++frames_;
}

}  // namespace thorgrasp::app
