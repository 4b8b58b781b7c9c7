#include "app/video.hpp"

#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <stdexcept>

namespace thorgrasp::app {

void draw_label(cv::Mat& image, const std::string& text, cv::Point origin, double scale) {
  int baseline = 0;
  const cv::Size size = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &baseline);
  cv::rectangle(image, origin + cv::Point(-3, baseline + 3), origin + cv::Point(size.width + 3, -size.height - 3),
                cv::Scalar(0, 0, 0), cv::FILLED);
  cv::putText(image, text, origin, cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
}

cv::Mat compose_panel(const cv::Mat& tracking_bgr, const cv::Mat& overview_bgr, const Hud& hud, cv::Size size) {
  cv::Mat overview = overview_bgr;
  const cv::Size overview_size(size.width - tracking_bgr.cols, tracking_bgr.rows);
  if (overview.size() != overview_size) cv::resize(overview_bgr, overview, overview_size, 0, 0, cv::INTER_AREA);
  cv::Mat panel;
  cv::hconcat(tracking_bgr, overview, panel);
  draw_label(panel, "tracking camera", cv::Point(8, panel.rows - 10));
  draw_label(panel, "overview", cv::Point(tracking_bgr.cols + 8, panel.rows - 10));
  char time_text[64];
  std::snprintf(time_text, sizeof time_text, "t = %6.3f s", hud.time_s);
  draw_label(panel, time_text, cv::Point(8, 22), 0.6);
  int y = 46;
  for (const std::string& line : hud.lines) {
    draw_label(panel, line, cv::Point(8, y));
    y += 22;
  }
  return panel;
}

namespace {
// Axes of a frame projected into the image: x red, y green, z blue.
void draw_axes(cv::Mat& bgr, const perception::CameraModel& camera, const Eigen::Isometry3d& T, double length_m,
               int thickness) {
  const Eigen::Isometry3d T_cam = camera.T_world_cam.inverse() * T;
  const Eigen::Vector3d origin = T_cam.translation();
  if (origin.z() <= 0.01) return;
  const Eigen::Vector2d o = camera.project(origin);
  const cv::Scalar colours[3] = {{40, 40, 230}, {40, 200, 40}, {230, 80, 40}};
  for (int axis = 0; axis < 3; ++axis) {
    const Eigen::Vector3d tip = origin + length_m * T_cam.linear().col(axis);
    if (tip.z() <= 0.01) continue;
    const Eigen::Vector2d e = camera.project(tip);
    cv::line(bgr, cv::Point2d(o.x(), o.y()), cv::Point2d(e.x(), e.y()), colours[axis], thickness, cv::LINE_AA);
  }
}
}  // namespace

void draw_tracking(cv::Mat& bgr, const perception::TrackResult& result, const perception::CameraModel& camera,
                   const Eigen::Isometry3d& T_world_estimate, const Eigen::Isometry3d& T_world_true, double axis_m) {
  // Mask tinted green, box yellow (red when lost).
  if (!result.mask.empty()) {
    cv::Mat tint(bgr.size(), bgr.type(), cv::Scalar(60, 220, 60));
    cv::Mat blended;
    cv::addWeighted(bgr, 0.55, tint, 0.45, 0.0, blended);
    blended.copyTo(bgr, result.mask);
  }
  if (result.box.area() > 0.0) {
    cv::rectangle(bgr, result.box, result.lost ? cv::Scalar(40, 40, 230) : cv::Scalar(0, 220, 255), 2, cv::LINE_AA);
  }
  draw_axes(bgr, camera, T_world_true, axis_m, 1);
  draw_axes(bgr, camera, T_world_estimate, axis_m, 3);
}

void draw_candidates(cv::Mat& bgr, const perception::CameraModel& camera, const std::vector<CandidateMarker>& candidates,
                     int chosen, double axis_m) {
  // Ghosts: feasible candidates in colour, the others grey, drawn on a copy blended at half strength.
  cv::Mat ghosts = bgr.clone();
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    if (static_cast<int>(i) == chosen) continue;
    if (candidates[i].feasible) {
      draw_axes(ghosts, camera, candidates[i].T_world_tcp, axis_m, 1);
      continue;
    }
    const Eigen::Vector3d p = camera.T_world_cam.inverse() * candidates[i].T_world_tcp.translation();
    if (p.z() <= 0.01) continue;
    const Eigen::Vector2d uv = camera.project(p);
    cv::circle(ghosts, cv::Point2d(uv.x(), uv.y()), 3, cv::Scalar(150, 150, 150), 1, cv::LINE_AA);
  }
  cv::addWeighted(bgr, 0.4, ghosts, 0.6, 0.0, bgr);
  // The followed candidate.
  if (chosen >= 0 && chosen < static_cast<int>(candidates.size())) {
    const Eigen::Isometry3d& T = candidates[static_cast<std::size_t>(chosen)].T_world_tcp;
    draw_axes(bgr, camera, T, 1.5 * axis_m, 3);
    const Eigen::Vector3d p = camera.T_world_cam.inverse() * T.translation();
    if (p.z() > 0.01) {
      const Eigen::Vector2d uv = camera.project(p);
      cv::circle(bgr, cv::Point2d(uv.x(), uv.y()), 7, cv::Scalar(0, 220, 255), 2, cv::LINE_AA);
    }
  }
}

void draw_path(cv::Mat& bgr, const perception::CameraModel& camera, const std::vector<Eigen::Vector3d>& points_world) {
  const Eigen::Isometry3d T_cam_world = camera.T_world_cam.inverse();
  std::optional<cv::Point2d> previous;
  for (const Eigen::Vector3d& p : points_world) {
    const Eigen::Vector3d c = T_cam_world * p;
    if (c.z() <= 0.01) {
      previous.reset();
      continue;
    }
    const Eigen::Vector2d uv = camera.project(c);
    const cv::Point2d point(uv.x(), uv.y());
    if (previous) cv::line(bgr, *previous, point, cv::Scalar(230, 220, 60), 1, cv::LINE_AA);
    previous = point;
  }
}

void draw_wire_box(cv::Mat& bgr, const perception::CameraModel& camera, const Eigen::Isometry3d& T_world_box,
                   const Eigen::Vector3d& size_m) {
  // Corner i has bit k set where it lies on the + side of axis k; an edge joins corners one bit apart.
  constexpr double kNearM = 0.01;
  const Eigen::Isometry3d T_cam_box = camera.T_world_cam.inverse() * T_world_box;
  Eigen::Vector3d corners[8];
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d sign((i & 1) ? 0.5 : -0.5, (i & 2) ? 0.5 : -0.5, (i & 4) ? 0.5 : -0.5);
    corners[i] = T_cam_box * size_m.cwiseProduct(sign);
  }
  for (int i = 0; i < 8; ++i) {
    for (int axis = 0; axis < 3; ++axis) {
      const int j = i | (1 << axis);
      if (j == i) continue;
      Eigen::Vector3d a = corners[i], b = corners[j];
      if (a.z() < kNearM && b.z() < kNearM) continue;
      if (a.z() < kNearM) a += (kNearM - a.z()) / (b.z() - a.z()) * (b - a);
      if (b.z() < kNearM) b += (kNearM - b.z()) / (a.z() - b.z()) * (a - b);
      const Eigen::Vector2d ua = camera.project(a), ub = camera.project(b);
      cv::line(bgr, cv::Point2d(ua.x(), ua.y()), cv::Point2d(ub.x(), ub.y()), cv::Scalar(230, 60, 230), 1, cv::LINE_AA);
    }
  }
}

}  // namespace thorgrasp::app
