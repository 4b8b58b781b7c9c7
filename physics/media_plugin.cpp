// thorgrasp's media plugin (libthorgrasp_media.so, loaded by physics/media.cpp at the first image
// or video file): images through OpenCV's codecs; MP4 on libavformat / libavcodec directly (OpenCV's
// FFmpeg writer passes no encoder options): H.264 through libx264 at a chosen preset, else MPEG-4
// part 2.
#include <algorithm>
#include <cstdint>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>
#include <string>
#include <system_error>

#include "physics/media_plugin.hpp"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/error.h>
#include <libavutil/frame.h>
#include <libavutil/log.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

namespace thorgrasp::physics {

namespace {

std::string av_message(int error) {
  char text[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(error, text, sizeof(text));
  return text;
}

class Mp4Encoder final : public VideoEncoder {
 public:
  Mp4Encoder(const std::filesystem::path& file, double fps, cv::Size size, const VideoEncoding& encoding)
      : file_(file), size_(size) {
    av_log_set_level(AV_LOG_ERROR);  // not the encoder's statistics on stderr; failures come as exceptions
    if (size.width < 2 || size.height < 2) {
      fail("the video must be at least 2 x 2 pixels, not " + std::to_string(size.width) + " x " + std::to_string(size.height), 0);
    }
    // YUV 4:2:0 needs even sides: an odd side is encoded one pixel shorter (the frame scaled to it).
    const int width = size.width / 2 * 2, height = size.height / 2 * 2;
    if (!(fps > 0.0)) fail("the video's frame rate must be positive", 0);
    if (file.has_parent_path()) {
      std::error_code error;
      std::filesystem::create_directories(file.parent_path(), error);
      if (error) fail("cannot create its folder: " + error.message(), 0);
    }

    int error = avformat_alloc_output_context2(&av_.format, nullptr, "mp4", file.string().c_str());
    if (error < 0 || !av_.format) fail("cannot create an MP4 container", error);
    const AVCodec* encoder = avcodec_find_encoder_by_name("libx264");
    codec_name_ = "avc1";
    if (!encoder) {
      encoder = avcodec_find_encoder(AV_CODEC_ID_MPEG4);
      codec_name_ = "mp4v";
    }
    if (!encoder) fail("cannot open an MP4 writer (neither H.264 through libx264 nor MPEG-4)", 0);

    av_.codec = avcodec_alloc_context3(encoder);
    if (!av_.codec) fail("out of memory", 0);
    av_.codec->width = width;
    av_.codec->height = height;
    av_.codec->pix_fmt = AV_PIX_FMT_YUV420P;
    const AVRational rate = av_d2q(fps, 100000);
    av_.codec->time_base = av_inv_q(rate);
    av_.codec->framerate = rate;
    av_.codec->gop_size = 2 * static_cast<int>(std::max(1.0, fps));  // a key frame every 2 s: seekable
    av_.codec->thread_count = encoding.encoder_threads;
    if (av_.format->oformat->flags & AVFMT_GLOBALHEADER) av_.codec->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    if (codec_name_ == "avc1") {
      av_opt_set(av_.codec->priv_data, "preset", encoding.x264_preset.c_str(), 0);
      av_opt_set(av_.codec->priv_data, "crf", std::to_string(encoding.x264_crf).c_str(), 0);
    } else {
      av_.codec->bit_rate = 4000000;
    }
    error = avcodec_open2(av_.codec, encoder, nullptr);
    if (error < 0) fail("cannot open the " + std::string(encoder->name) + " encoder", error);

    av_.stream = avformat_new_stream(av_.format, nullptr);
    if (!av_.stream) fail("out of memory", 0);
    av_.stream->time_base = av_.codec->time_base;
    av_.stream->avg_frame_rate = rate;
    error = avcodec_parameters_from_context(av_.stream->codecpar, av_.codec);
    if (error < 0) fail("cannot describe the video stream", error);
    error = avio_open(&av_.format->pb, file.string().c_str(), AVIO_FLAG_WRITE);
    if (error < 0) fail("cannot open the file for writing", error);
    error = avformat_write_header(av_.format, nullptr);
    if (error < 0) fail("cannot write the MP4 header", error);
    open_ = true;

    av_.frame = av_frame_alloc();
    av_.packet = av_packet_alloc();
    if (!av_.frame || !av_.packet) fail("out of memory", 0);
    av_.frame->format = av_.codec->pix_fmt;
    av_.frame->width = width;
    av_.frame->height = height;
    error = av_frame_get_buffer(av_.frame, 0);
    if (error < 0) fail("out of memory", error);
    av_.convert = sws_getContext(size.width, size.height, AV_PIX_FMT_BGR24, width, height, AV_PIX_FMT_YUV420P,
                              SWS_BILINEAR, nullptr, nullptr, nullptr);
    if (!av_.convert) fail("cannot convert BGR to YUV 4:2:0", 0);
  }

  void write(const cv::Mat& bgr) override {
    if (!open_) throw std::logic_error("VideoEncoder::write: the file is closed");
    if (bgr.size() != size_ || bgr.type() != CV_8UC3) throw std::invalid_argument("VideoEncoder::write: wrong frame size or type");
    const int error = av_frame_make_writable(av_.frame);  // the encoder may still hold the last one
    if (error < 0) fail("out of memory", error);
    const std::uint8_t* source[1] = {bgr.data};
    const int stride[1] = {static_cast<int>(bgr.step[0])};
    sws_scale(av_.convert, source, stride, 0, bgr.rows, av_.frame->data, av_.frame->linesize);
    av_.frame->pts = next_pts_++;
    encode(av_.frame);
  }

  void close() override {
    if (!open_) return;
    open_ = false;
    encode(nullptr);
    const int error = av_write_trailer(av_.format);
    if (error < 0) fail("cannot finish the MP4", error);
    avio_closep(&av_.format->pb);
  }

  std::string codec() const override { return codec_name_; }

 private:
  [[noreturn]] void fail(const std::string& what, int error) const {
    throw std::runtime_error(file_.string() + ": " + what + (error < 0 ? ": " + av_message(error) : std::string()));
  }

  // Sends `f` (nullptr: flush) and writes every packet the encoder returns.
  void encode(const AVFrame* f) {
    int error = avcodec_send_frame(av_.codec, f);
    if (error < 0) fail("cannot encode a frame", error);
    while ((error = avcodec_receive_packet(av_.codec, av_.packet)) >= 0) {
      if (av_.packet->duration == 0) av_.packet->duration = 1;  // one frame, in the codec's time base: the file's length and rate
      av_packet_rescale_ts(av_.packet, av_.codec->time_base, av_.stream->time_base);
      av_.packet->stream_index = av_.stream->index;
      error = av_interleaved_write_frame(av_.format, av_.packet);
      if (error < 0) fail("cannot write a packet", error);
    }
    if (error != AVERROR(EAGAIN) && error != AVERROR_EOF) fail("cannot encode a frame", error);
  }

  // FFmpeg's objects, freed with the encoder, or when its constructor gives up halfway
  struct Handles {
    AVFormatContext* format = nullptr;
    AVCodecContext* codec = nullptr;
    AVStream* stream = nullptr;  // the container's
    AVFrame* frame = nullptr;
    AVPacket* packet = nullptr;
    SwsContext* convert = nullptr;
    ~Handles() {
      sws_freeContext(convert);
      av_packet_free(&packet);
      av_frame_free(&frame);
      avcodec_free_context(&codec);
      if (format) {
        if (format->pb) avio_closep(&format->pb);
        avformat_free_context(format);
      }
    }
  };

  std::filesystem::path file_;
  cv::Size size_;
  std::string codec_name_;
  Handles av_;
  std::int64_t next_pts_ = 0;
  bool open_ = false;  // the header is written and the trailer is not
};

cv::Mat read_image_file(const std::filesystem::path& file) { return cv::imread(file.string(), cv::IMREAD_COLOR); }

bool write_image_file(const std::filesystem::path& file, const cv::Mat& image) {
  try {
    return cv::imwrite(file.string(), image);
  } catch (const cv::Exception&) {  // no writer for the extension, or an image it cannot write
    return false;
  }
}

std::unique_ptr<VideoEncoder> open_mp4(const std::filesystem::path& file, double fps, cv::Size size,
                                       const VideoEncoding& encoding) {
  return std::make_unique<Mp4Encoder>(file, fps, size, encoding);
}

const MediaPlugin kPlugin{kMediaPluginVersion, read_image_file, write_image_file, open_mp4};

}  // namespace

}  // namespace thorgrasp::physics

extern "C" __attribute__((visibility("default"))) const thorgrasp::physics::MediaPlugin* thorgrasp_media_plugin() {
  return &thorgrasp::physics::kPlugin;
}
