#include "perception/target_mask.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>

namespace thorgrasp::perception {

cv::Mat predict_depth(const PointCloud& template_object, const Pose& T_world_object, const CameraModel& camera,
                      const cv::Rect& roi, const MaskConfig& config) {
  // Splat the template's points (nearest wins) into the region: each pixel the least depth of the
  // squares over it, 0 where none is. The depths are compared as floats, which decides as comparing
  // the double with the float already there (rounding keeps the order), and the empty pixels start
  // at +inf so that the inner loop is a plain minimum.
  constexpr float kEmpty = std::numeric_limits<float>::infinity();
  cv::Mat depth(roi.size(), CV_32FC1, cv::Scalar(0));
  if (roi.area() <= 0) return depth;  // nothing of the image to predict (the box left the view)
  depth.setTo(kEmpty);
  const Pose T_cam_object = camera.T_world_cam.inverse() * T_world_object;
  const int r = config.splat_radius_px;
  for (const Eigen::Vector3d& p_object : template_object) {
    const Eigen::Vector3d p = T_cam_object * p_object;
    if (p.z() <= 1e-3) continue;
    const Eigen::Vector2d uv = camera.project(p);
    const int u = static_cast<int>(std::lround(uv.x())) - roi.x;
    const int v = static_cast<int>(std::lround(uv.y())) - roi.y;
    const float z = static_cast<float>(p.z());
    const int x0 = std::max(0, u - r), x1 = std::min(roi.width - 1, u + r);
    for (int y = std::max(0, v - r); y <= std::min(roi.height - 1, v + r); ++y) {
      float* row = depth.ptr<float>(y);
      for (int x = x0; x <= x1; ++x) row[x] = std::min(row[x], z);
    }
  }
  depth.setTo(0.0f, depth == kEmpty);  // a point beyond the float range counts as none
  // Close the gaps between splats: a max filter of the "nearness" fills holes without eroding edges much.
  if (config.hole_fill_px > 0) {
    cv::Mat filled;
    const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(config.hole_fill_px, config.hole_fill_px));
    cv::Mat valid = depth > 0;
    cv::Mat nearness;
    cv::Mat inverse = 1.0 / (depth + 1e-6);
    inverse.setTo(0, ~valid);
    cv::morphologyEx(inverse, nearness, cv::MORPH_CLOSE, kernel);
    cv::Mat closed = 1.0 / (nearness + 1e-12);
    closed.setTo(0, nearness < 1e-3);
    // Keep measured splats where they exist, closed values in the gaps.
    depth.copyTo(filled);
    closed.copyTo(filled, ~valid);
    depth = filled;
  }
  return depth;
}

double see_through_fraction(const PointCloud& template_object, const Pose& T_world_object, const RgbdFrame& frame,
                            double band_m, int window_px) {
  // Each template point against the nearest depth measured around the pixel it projects to.
  const CameraModel& camera = frame.camera;
  const Pose T_cam_object = camera.T_world_cam.inverse() * T_world_object;
  const int w = std::max(0, window_px);
  int counted = 0, behind = 0;
  for (const Eigen::Vector3d& p_object : template_object) {
    const Eigen::Vector3d p = T_cam_object * p_object;
    if (p.z() <= 1e-3) continue;
    const Eigen::Vector2d uv = camera.project(p);
    const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
    if (u < 0 || v < 0 || u >= frame.depth_m.cols || v >= frame.depth_m.rows) continue;
    float nearest = std::numeric_limits<float>::infinity();
    for (int y = std::max(0, v - w); y <= std::min(frame.depth_m.rows - 1, v + w); ++y) {
      const float* row = frame.depth_m.ptr<float>(y);
      for (int x = std::max(0, u - w); x <= std::min(frame.depth_m.cols - 1, u + w); ++x) {
        if (row[x] > 0.0f && row[x] < nearest) nearest = row[x];
      }
    }
    if (!std::isfinite(nearest)) continue;
    ++counted;
    if (nearest > p.z() + band_m) ++behind;
  }
  return counted > 0 ? static_cast<double>(behind) / counted : 0.0;
}

namespace {
int bin_index(const cv::Vec3b& c, int bins) {
  const int b = c[0] * bins / 256, g = c[1] * bins / 256, r = c[2] * bins / 256;
  return (b * bins + g) * bins + r;
}
}  // namespace

void ColourModel::learn(const cv::Mat& bgr, const cv::Mat& target_mask, const cv::Rect& region, int bins,
                        double neighbour_weight) {
  // Count target and background colours in the region; the background gets one count per bin so
  // that no bin is zero there.
  bins_ = bins;
  const int n = bins * bins * bins;
  cv::Mat counts(1, n, CV_32FC1, cv::Scalar(0.0f));
  background_ = cv::Mat(1, n, CV_32FC1, cv::Scalar(1.0f));
  const cv::Rect r = region & cv::Rect(0, 0, bgr.cols, bgr.rows);
  for (int y = r.y; y < r.y + r.height; ++y) {
    for (int x = r.x; x < r.x + r.width; ++x) {
      const int bin = bin_index(bgr.at<cv::Vec3b>(y, x), bins);
      (target_mask.at<std::uint8_t>(y, x) ? counts : background_).at<float>(bin) += 1.0f;
    }
  }

  // The target's counts spread to the neighbouring bins, plus a vanishing prior: a colour far from
  // every target colour has a ratio near 0.
  target_ = cv::Mat(1, n, CV_32FC1, cv::Scalar(1e-6f));
  for (int b = 0; b < bins; ++b) {
    for (int g = 0; g < bins; ++g) {
      for (int rr = 0; rr < bins; ++rr) {
        const float c = counts.at<float>((b * bins + g) * bins + rr);
        if (c == 0.0f) continue;
        for (int db = -1; db <= 1; ++db) {
          for (int dg = -1; dg <= 1; ++dg) {
            for (int dr = -1; dr <= 1; ++dr) {
              const int nb = b + db, ng = g + dg, nr = rr + dr;
              if (nb < 0 || ng < 0 || nr < 0 || nb >= bins || ng >= bins || nr >= bins) continue;
              const bool centre = db == 0 && dg == 0 && dr == 0;
              target_.at<float>((nb * bins + ng) * bins + nr) += c * (centre ? 1.0f : static_cast<float>(neighbour_weight));
            }
          }
        }
      }
    }
  }
  target_ /= cv::sum(target_)[0];
  background_ /= cv::sum(background_)[0];
}

cv::Mat ColourModel::ratio(const cv::Mat& bgr, const cv::Rect& roi) const {
  cv::Mat out(roi.size(), CV_32FC1);
  for (int y = 0; y < roi.height; ++y) {
    const cv::Vec3b* in = bgr.ptr<cv::Vec3b>(roi.y + y) + roi.x;
    float* row = out.ptr<float>(y);
    for (int x = 0; x < roi.width; ++x) {
      const int bin = bin_index(in[x], bins_);
      row[x] = target_.at<float>(bin) / background_.at<float>(bin);
    }
  }
  return out;
}

cv::Mat target_mask(const RgbdFrame& frame, const cv::Rect2d& box, const cv::Mat& predicted_depth_roi,
                    const cv::Rect& roi, const ColourModel& colour, const Eigen::Vector4d& table_plane,
                    const MaskConfig& config) {
  cv::Mat mask(frame.depth_m.size(), CV_8UC1, cv::Scalar(0));
  const cv::Rect inside = cv::Rect(box) & roi & cv::Rect(0, 0, frame.depth_m.cols, frame.depth_m.rows);
  if (inside.area() == 0) return mask;
  const cv::Mat ratio = (config.use_colour && !colour.empty()) ? colour.ratio(frame.rgb, inside) : cv::Mat();
  const Eigen::Vector3d n_world = table_plane.head<3>();
  const CameraModel& camera = frame.camera;

  for (int y = inside.y; y < inside.y + inside.height; ++y) {
    const float* depth = frame.depth_m.ptr<float>(y);
    const float* predicted = predicted_depth_roi.ptr<float>(y - roi.y);
    std::uint8_t* out = mask.ptr<std::uint8_t>(y);
    for (int x = inside.x; x < inside.x + inside.width; ++x) {
      const float z = depth[x];
      const float z_pred = predicted[x - roi.x];
      if (!(z > 0.0f) || !std::isfinite(z) || z_pred <= 0.0f) continue;
      // Depth: on the predicted surface, not in front of it (occluder), not far behind (background).
      if (z < z_pred - config.occluder_margin_m || z > z_pred + config.depth_band_m) continue;
      // Not the table.
      const Eigen::Vector3d p = camera.back_project_world(x, y, z);
      if (n_world.dot(p) + table_plane[3] < config.table_margin_m) continue;
      // Colour of the target.
      if (!ratio.empty() && ratio.at<float>(y - inside.y, x - inside.x) < config.colour_min_ratio) continue;
      out[x] = 255;
    }
  }
  return mask;
}

}  // namespace thorgrasp::perception
