#pragma once
// What the media plugin (physics/media_plugin.cpp) hands physics/media.cpp: its functions, behind
// one C entry point. Private to physics/: users call physics/media.hpp.

#include "physics/media.hpp"

namespace thorgrasp::physics {

/// Raised with each change of the table below; a plugin of another version is refused.
constexpr int kMediaPluginVersion = 1;

struct MediaPlugin {
  int version = kMediaPluginVersion;
  cv::Mat (*read_image)(const std::filesystem::path& file);
  bool (*write_image)(const std::filesystem::path& file, const cv::Mat& image);
  std::unique_ptr<VideoEncoder> (*open_video)(const std::filesystem::path& file, double fps, cv::Size size,
                                              const VideoEncoding& encoding);
};

}  // namespace thorgrasp::physics

/// The plugin's entry point (its only exported symbol).
extern "C" const thorgrasp::physics::MediaPlugin* thorgrasp_media_plugin();
