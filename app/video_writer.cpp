// The MP4 writer on libavformat / libavcodec directly (OpenCV's FFmpeg writer passes no encoder
// options): H.264 through libx264 at a chosen preset, else MPEG-4 part 2.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <system_error>
#include <stdexcept>
#include <string>

#include "app/video.hpp"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/error.h>
#include <libavutil/frame.h>
#include <libavutil/log.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

namespace thorgrasp::app {

namespace {

std::string av_message(int error) {
  char text[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(error, text, sizeof(text));
  return text;
}

}  // namespace

struct VideoWriter::Encoder {
  std::filesystem::path file;
  AVFormatContext* format = nullptr;
  AVCodecContext* codec = nullptr;
  AVStream* stream = nullptr;
  AVFrame* frame = nullptr;
  AVPacket* packet = nullptr;
  SwsContext* convert = nullptr;
  std::int64_t next_pts = 0;
  bool open = false;  // the header is written and the trailer is not

  ~Encoder() {
    sws_freeContext(convert);
    av_packet_free(&packet);
    av_frame_free(&frame);
    avcodec_free_context(&codec);
    if (format) {
      if (format->pb) avio_closep(&format->pb);
      avformat_free_context(format);
    }
  }

  [[noreturn]] void fail(const std::string& what, int error) const {
    throw std::runtime_error(file.string() + ": " + what + (error < 0 ? ": " + av_message(error) : std::string()));
  }

  // Sends `f` (nullptr: flush) and writes every packet the encoder returns.
  void encode(const AVFrame* f) {
    int error = avcodec_send_frame(codec, f);
    if (error < 0) fail("cannot encode a frame", error);
    while ((error = avcodec_receive_packet(codec, packet)) >= 0) {
      if (packet->duration == 0) packet->duration = 1;  // one frame, in the codec's time base: the file's length and rate
      av_packet_rescale_ts(packet, codec->time_base, stream->time_base);
      packet->stream_index = stream->index;
      error = av_interleaved_write_frame(format, packet);
      if (error < 0) fail("cannot write a packet", error);
    }
    if (error != AVERROR(EAGAIN) && error != AVERROR_EOF) fail("cannot encode a frame", error);
  }
};

VideoWriter::VideoWriter(const std::filesystem::path& file, double fps, cv::Size size, const VideoSettings& settings)
    : size_(size), encoder_(std::make_unique<Encoder>()) {
  Encoder& e = *encoder_;
  e.file = file;
  av_log_set_level(AV_LOG_ERROR);  // not the encoder's statistics on stderr; failures come as exceptions
  if (size.width < 2 || size.height < 2) {
    e.fail("the video must be at least 2 x 2 pixels, not " + std::to_string(size.width) + " x " + std::to_string(size.height), 0);
  }
  // YUV 4:2:0 needs even sides: an odd side is encoded one pixel shorter (the frame scaled to it).
  const int width = size.width / 2 * 2, height = size.height / 2 * 2;
  if (!(fps > 0.0)) e.fail("the video's frame rate must be positive", 0);
  if (file.has_parent_path()) {
    std::error_code error;
    std::filesystem::create_directories(file.parent_path(), error);
    if (error) e.fail("cannot create its folder: " + error.message(), 0);
  }

  int error = avformat_alloc_output_context2(&e.format, nullptr, "mp4", file.string().c_str());
  if (error < 0 || !e.format) e.fail("cannot create an MP4 container", error);
  const AVCodec* codec = avcodec_find_encoder_by_name("libx264");
  codec_ = "avc1";
  if (!codec) {
    codec = avcodec_find_encoder(AV_CODEC_ID_MPEG4);
    codec_ = "mp4v";
  }
  if (!codec) e.fail("cannot open an MP4 writer (neither H.264 through libx264 nor MPEG-4)", 0);

  e.codec = avcodec_alloc_context3(codec);
  if (!e.codec) e.fail("out of memory", 0);
  e.codec->width = width;
  e.codec->height = height;
  e.codec->pix_fmt = AV_PIX_FMT_YUV420P;
  const AVRational rate = av_d2q(fps, 100000);
  e.codec->time_base = av_inv_q(rate);
  e.codec->framerate = rate;
  e.codec->gop_size = 2 * static_cast<int>(std::max(1.0, fps));  // a key frame every 2 s: seekable
  e.codec->thread_count = settings.encoder_threads;
  if (e.format->oformat->flags & AVFMT_GLOBALHEADER) e.codec->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
  if (codec_ == "avc1") {
    av_opt_set(e.codec->priv_data, "preset", settings.x264_preset.c_str(), 0);
    av_opt_set(e.codec->priv_data, "crf", std::to_string(settings.x264_crf).c_str(), 0);
  } else {
    e.codec->bit_rate = 4000000;
  }
  error = avcodec_open2(e.codec, codec, nullptr);
  if (error < 0) e.fail("cannot open the " + std::string(codec->name) + " encoder", error);

  e.stream = avformat_new_stream(e.format, nullptr);
  if (!e.stream) e.fail("out of memory", 0);
  e.stream->time_base = e.codec->time_base;
  e.stream->avg_frame_rate = rate;
  error = avcodec_parameters_from_context(e.stream->codecpar, e.codec);
  if (error < 0) e.fail("cannot describe the video stream", error);
  error = avio_open(&e.format->pb, file.string().c_str(), AVIO_FLAG_WRITE);
  if (error < 0) e.fail("cannot open the file for writing", error);
  error = avformat_write_header(e.format, nullptr);
  if (error < 0) e.fail("cannot write the MP4 header", error);
  e.open = true;

  e.frame = av_frame_alloc();
  e.packet = av_packet_alloc();
  if (!e.frame || !e.packet) e.fail("out of memory", 0);
  e.frame->format = e.codec->pix_fmt;
  e.frame->width = width;
  e.frame->height = height;
  error = av_frame_get_buffer(e.frame, 0);
  if (error < 0) e.fail("out of memory", error);
  e.convert = sws_getContext(size.width, size.height, AV_PIX_FMT_BGR24, width, height, AV_PIX_FMT_YUV420P,
                             SWS_BILINEAR, nullptr, nullptr, nullptr);
  if (!e.convert) e.fail("cannot convert BGR to YUV 4:2:0", 0);
}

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
  if (!encoder_ || !encoder_->open) return;
  Encoder& e = *encoder_;
  e.open = false;
  e.encode(nullptr);
  const int error = av_write_trailer(e.format);
  if (error < 0) e.fail("cannot finish the MP4", error);
  avio_closep(&e.format->pb);
}

void VideoWriter::write(const cv::Mat& bgr) {
  if (!encoder_ || !encoder_->open) throw std::logic_error("VideoWriter::write: the file is closed");
  if (bgr.size() != size_ || bgr.type() != CV_8UC3) throw std::invalid_argument("VideoWriter::write: wrong frame size or type");
  Encoder& e = *encoder_;
  const int error = av_frame_make_writable(e.frame);  // the encoder may still hold the last one
  if (error < 0) e.fail("out of memory", error);
  const std::uint8_t* source[1] = {bgr.data};
  const int stride[1] = {static_cast<int>(bgr.step[0])};
  sws_scale(e.convert, source, stride, 0, bgr.rows, e.frame->data, e.frame->linesize);
  e.frame->pts = e.next_pts++;
  e.encode(e.frame);
  ++frames_;
}

}  // namespace thorgrasp::app
