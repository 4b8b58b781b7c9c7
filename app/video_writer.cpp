// The MP4 writer: the media plugin's encoder (physics/media.hpp) with the episode's settings.
#include <cstdio>
#include <stdexcept>
#include <string>

#include "app/video.hpp"
#include "physics/media.hpp"

namespace thorgrasp::app {

VideoWriter::VideoWriter(const std::filesystem::path& file, double fps, cv::Size size, const VideoSettings& settings)
    : size_(size),
      encoder_(physics::open_video(file, fps, size, {settings.x264_preset, settings.x264_crf, settings.encoder_threads})),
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
  if (!encoder_ || closed_) return;
  closed_ = true;
  encoder_->close();
}

void VideoWriter::write(const cv::Mat& bgr) {
  if (!encoder_ || closed_) throw std::logic_error("VideoWriter::write: the file is closed");
  if (bgr.size() != size_ || bgr.type() != CV_8UC3) throw std::invalid_argument("VideoWriter::write: wrong frame size or type");
  encoder_->write(bgr);
  ++frames_;
}

}  // namespace thorgrasp::app
