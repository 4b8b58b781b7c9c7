#pragma once
// Image and video files, read and written by thorgrasp's media plugin (libthorgrasp_media.so:
// OpenCV's image codecs and FFmpeg's libraries), loaded at the first call. Those libraries and the
// ones they need are some 200 shared objects, which would cost every thorgrasp process about
// 0.17 s to load and link (a fifth of a second before `--help` answers, and at every episode a
// campaign starts); most processes never read an image. The plugin is looked for next to the
// running executable, then where the build put it.

#include <filesystem>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>

namespace thorgrasp::physics {

/// An image file as 8-bit BGR (what OpenCV reads: PNG, JPEG, ...); empty when the file cannot be
/// read or decoded. Throws std::runtime_error when the plugin cannot be loaded.
cv::Mat read_image(const std::filesystem::path& file);

/// Writes an image (its format from the extension, as OpenCV does). Throws std::runtime_error naming
/// the file when it cannot be written, or when the plugin cannot be loaded.
void write_image(const std::filesystem::path& file, const cv::Mat& image);

/// How an MP4 is encoded. The preset trades encoder time for file size at the same quality (the
/// constant rate factor): x264's "veryfast" takes about 60 % of the CPU time of its default
/// "medium", for a file about a quarter larger (docs/performance.md).
struct VideoEncoding {
  std::string x264_preset = "veryfast";
  int x264_crf = 23;        ///< x264's constant rate factor (its default; lower: better and larger)
  int encoder_threads = 1;  ///< the encoder's own threads (0: the encoder's choice); 1 encodes on the caller's thread
};

/// An open MP4 file that takes BGR frames of its size.
class VideoEncoder {
 public:
  virtual ~VideoEncoder() = default;
  /// Encodes one CV_8UC3 frame of the size the file was opened with; std::invalid_argument for
  /// another, std::logic_error once closed.
  virtual void write(const cv::Mat& bgr) = 0;
  /// Flushes the encoder and writes the trailer (once; later calls do nothing); throws
  /// std::runtime_error naming the file.
  virtual void close() = 0;
  /// "avc1" (H.264 through libx264) or "mp4v" (MPEG-4 part 2).
  virtual std::string codec() const = 0;
};

/// Opens an MP4 (its folder created) for frames of `size` at `fps`. Throws std::runtime_error naming
/// the file when it cannot be written (no encoder, a size under 2 x 2, an unwritable path).
std::unique_ptr<VideoEncoder> open_video(const std::filesystem::path& file, double fps, cv::Size size,
                                         const VideoEncoding& encoding);

/// The plugin's file: libthorgrasp_media.so next to the running executable if it is there, else
/// where the build wrote it.
std::filesystem::path media_plugin_file();

}  // namespace thorgrasp::physics
