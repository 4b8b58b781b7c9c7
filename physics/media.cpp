#include "physics/media.hpp"

#include <dlfcn.h>
#include <unistd.h>

#include <stdexcept>
#include <string>
#include <system_error>

#include "physics/media_plugin.hpp"

namespace thorgrasp::physics {

namespace {

namespace fs = std::filesystem;

constexpr const char* kPluginName = "libthorgrasp_media.so";

// Loads the plugin once a process (kept loaded: its encoders' code runs until the process ends).
// A failure is reported at every call that needs the plugin.
const MediaPlugin& plugin() {
  static const MediaPlugin* loaded = [] {
    const fs::path file = media_plugin_file();
    void* handle = dlopen(file.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (handle == nullptr) {
      const char* why = dlerror();
      throw std::runtime_error("cannot load thorgrasp's media plugin (image and video files) " + file.string() + ": " +
                               (why != nullptr ? why : "unknown error"));
    }
    using Entry = const MediaPlugin* (*)();
    const auto entry = reinterpret_cast<Entry>(dlsym(handle, "thorgrasp_media_plugin"));
    const MediaPlugin* functions = entry != nullptr ? entry() : nullptr;
    if (functions == nullptr || functions->version != kMediaPluginVersion) {
      throw std::runtime_error(file.string() + ": not thorgrasp's media plugin of this build (version " +
                               std::to_string(kMediaPluginVersion) + ")");
    }
    return functions;
  }();
  return *loaded;
}

}  // namespace

fs::path media_plugin_file() {
  std::error_code error;
  const fs::path executable = fs::read_symlink("/proc/self/exe", error);
  if (!error) {
    const fs::path beside = executable.parent_path() / kPluginName;
    if (fs::exists(beside, error)) return beside;
  }
  return THORGRASP_MEDIA_PLUGIN_BUILT;  // the build tree's (test executables live in a folder below it)
}

cv::Mat read_image(const fs::path& file) { return plugin().read_image(file); }

void write_image(const fs::path& file, const cv::Mat& image) {
  if (!plugin().write_image(file, image)) throw std::runtime_error(file.string() + ": cannot write the image");
}

std::unique_ptr<VideoEncoder> open_video(const fs::path& file, double fps, cv::Size size, const VideoEncoding& encoding) {
  return plugin().open_video(file, fps, size, encoding);
}

}  // namespace thorgrasp::physics
