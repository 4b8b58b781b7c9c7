#include "perception/siamese_tracker.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <opencv2/imgproc.hpp>

namespace thorgrasp::perception {
namespace {

// A smooth random colour texture with blobs of about `blob_px`
cv::Mat texture(cv::Size size, int blob_px, cv::RNG& rng) {
  cv::Mat coarse(std::max(2, size.height / blob_px), std::max(2, size.width / blob_px), CV_8UC3);
  rng.fill(coarse, cv::RNG::UNIFORM, 0, 256);
  cv::Mat fine;
  cv::resize(coarse, fine, size, 0.0, 0.0, cv::INTER_CUBIC);
  return fine;
}

// A textured rectangle on a textured 640x480 background, rendered with pixel noise
struct SyntheticScene {
  cv::Mat background;
  cv::Mat target;
  cv::Mat occluder;
  mutable cv::RNG noise_rng{99};

  explicit SyntheticScene(cv::Size target_size = {64, 48}, std::uint64_t seed = 5) {
    cv::RNG rng(seed);
    background = texture({640, 480}, 12, rng);
    cv::Mat detail = texture({640, 480}, 3, rng);
    cv::addWeighted(background, 0.7, detail, 0.3, 0.0, background);
    target = texture(target_size, 8, rng);
    cv::rectangle(target, cv::Rect(cv::Point(0, 0), target_size), cv::Scalar(20, 20, 20), 2);
    occluder = texture(target_size, 10, rng);
  }

  // The true box of the target centred at `centre_px` with `scale`
  cv::Rect2d box(cv::Point2d centre_px, double scale = 1.0) const {
    const double w = scale * target.cols, h = scale * target.rows;
    return {centre_px.x - 0.5 * w, centre_px.y - 0.5 * h, w, h};
  }

  // A frame; `occluded_share` of the target's width (from the left) hidden behind the occluder
  cv::Mat render(cv::Point2d centre_px, double scale = 1.0, bool with_target = true,
                 double occluded_share = 0.0) const {
    cv::Mat frame = background.clone();
    const cv::Matx23d M(scale, 0.0, centre_px.x - scale * 0.5 * (target.cols - 1), 0.0, scale,
                        centre_px.y - scale * 0.5 * (target.rows - 1));
    if (with_target) cv::warpAffine(target, frame, M, frame.size(), cv::INTER_LINEAR, cv::BORDER_TRANSPARENT);
    if (occluded_share > 0.0) {
      const cv::Mat part = occluder(cv::Rect(0, 0, static_cast<int>(occluded_share * occluder.cols), occluder.rows));
      cv::warpAffine(part, frame, M, frame.size(), cv::INTER_LINEAR, cv::BORDER_TRANSPARENT);
    }
    cv::Mat noise(frame.size(), CV_16SC3);
    noise_rng.fill(noise, cv::RNG::NORMAL, 0.0, 4.0);
    cv::Mat noisy;
    frame.convertTo(noisy, CV_16SC3);
    noisy += noise;
    noisy.convertTo(frame, CV_8UC3);
    return frame;
  }
};

SiameseTracker make_tracker() {
  return SiameseTracker(SiameseConfig{}, ThorConfig{}, std::make_unique<GradientColourFeatures>());
}

cv::Point2d centre_of(const cv::Rect2d& box) { return {box.x + 0.5 * box.width, box.y + 0.5 * box.height}; }

double distance_px(cv::Point2d a, cv::Point2d b) { return std::hypot(a.x - b.x, a.y - b.y); }

// Known motion of (3, -1.5) px per frame: the centre stays within 2 px for 50 frames
TEST(SiameseTracker, FollowsTranslationWithinTwoPixels) {
  const SyntheticScene scene;
  SiameseTracker tracker = make_tracker();
  cv::Point2d centre(200.0, 300.0);
  tracker.initialize(scene.render(centre), scene.box(centre));
  double worst_px = 0.0;
  for (int frame = 1; frame <= 50; ++frame) {
    centre += cv::Point2d(3.0, -1.5);
    const SiameseResult r = tracker.track(scene.render(centre));
    const double error_px = distance_px(centre_of(r.box), centre);
    worst_px = std::max(worst_px, error_px);
    EXPECT_LE(error_px, 2.0) << "frame " << frame;
    EXPECT_GT(r.score, 0.5) << "frame " << frame;
  }
  RecordProperty("worst_centre_error_px", std::to_string(worst_px));
  // The STM received a template every 10 frames
  EXPECT_NE(tracker.memory().short_term().back().id, 0u);
}

// A large target (200x150 px): crops are downscaled by 2-3 with a box prefilter; still within 2 px
TEST(SiameseTracker, FollowsLargeTarget) {
  const SyntheticScene scene({200, 150}, 8);
  SiameseTracker tracker = make_tracker();
  cv::Point2d centre(300.0, 240.0);
  tracker.initialize(scene.render(centre), scene.box(centre));
  for (int frame = 1; frame <= 40; ++frame) {
    centre += cv::Point2d(2.5, -1.0);
    const SiameseResult r = tracker.track(scene.render(centre));
    EXPECT_LE(distance_px(centre_of(r.box), centre), 2.0) << "frame " << frame;
    EXPECT_NEAR(r.box.width / scene.target.cols, 1.0, 0.05) << "frame " << frame;
  }
}

// The target grows by 10 % over 20 frames while drifting: the box size follows within 5 %
TEST(SiameseTracker, FollowsScaleChange) {
  const SyntheticScene scene;
  SiameseTracker tracker = make_tracker();
  cv::Point2d centre(320.0, 240.0);
  tracker.initialize(scene.render(centre), scene.box(centre));
  double scale = 1.0;
  SiameseResult r;
  for (int frame = 1; frame <= 35; ++frame) {
    if (frame <= 20) scale = 1.0 + 0.1 * frame / 20.0;
    centre += cv::Point2d(1.0, 0.5);
    r = tracker.track(scene.render(centre, scale));
  }
  EXPECT_NEAR(r.box.width / (scale * scene.target.cols), 1.0, 0.05);
  EXPECT_NEAR(r.box.height / (scale * scene.target.rows), 1.0, 0.05);
  EXPECT_LE(distance_px(centre_of(r.box), centre), 3.0);
}

// An occluder hides 40 % of the target for 10 frames: the tracker keeps it (within 5 px after)
TEST(SiameseTracker, SurvivesPartialOcclusion) {
  const SyntheticScene scene;
  SiameseTracker tracker = make_tracker();
  cv::Point2d centre(250.0, 200.0);
  tracker.initialize(scene.render(centre), scene.box(centre));
  for (int frame = 1; frame <= 35; ++frame) {
    centre += cv::Point2d(1.0, 1.0);
    const bool occluded = frame >= 11 && frame <= 20;
    const SiameseResult r = tracker.track(scene.render(centre, 1.0, true, occluded ? 0.4 : 0.0));
    if (frame > 20) {
      EXPECT_LE(distance_px(centre_of(r.box), centre), 5.0) << "frame " << frame;
    }
  }
}

// After a jump of 150 px, redetect() finds the target in the whole frame and tracking resumes
TEST(SiameseTracker, RedetectFindsTargetAfterJump) {
  const SyntheticScene scene;
  SiameseTracker tracker = make_tracker();
  cv::Point2d centre(180.0, 160.0);
  tracker.initialize(scene.render(centre), scene.box(centre));
  for (int frame = 1; frame <= 5; ++frame) tracker.track(scene.render(centre));

  centre += cv::Point2d(120.0, 90.0);  // 150 px
  const cv::Mat jumped = scene.render(centre);
  const SiameseResult found = tracker.redetect(jumped);
  EXPECT_GE(found.score, tracker.config().score_threshold);
  EXPECT_TRUE(found.from_ltm);
  EXPECT_LE(distance_px(centre_of(found.box), centre), 3.0);
  for (int frame = 1; frame <= 5; ++frame) {
    centre += cv::Point2d(-2.0, 1.0);
    const SiameseResult r = tracker.track(scene.render(centre));
    EXPECT_LE(distance_px(centre_of(r.box), centre), 2.0) << "frame " << frame;
  }
}

// A table scene as the tracking camera sees one: a brown table with a grey wall along the top, and the target, an orange can-like bar, standing on it.
cv::Mat table_frame(cv::Point2d can_centre_px, bool with_can, cv::RNG& rng) {
  cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(60, 90, 130));                         // table (BGR)
  cv::rectangle(frame, cv::Rect(0, 0, 640, 110), cv::Scalar(120, 120, 120), cv::FILLED);   // wall
  if (with_can) {
    // A cylinder's shading: darker towards both sides
    const cv::Rect can(static_cast<int>(can_centre_px.x) - 20, static_cast<int>(can_centre_px.y) - 60, 40, 120);
    for (int x = 0; x < can.width; ++x) {
      const double shade = 0.55 + 0.45 * std::sin(M_PI * (x + 0.5) / can.width);
      cv::line(frame, {can.x + x, can.y}, {can.x + x, can.y + can.height - 1},
               cv::Scalar(30 * shade, 120 * shade, 230 * shade));
    }
  }
  cv::Mat noise(frame.size(), CV_16SC3), noisy;
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 3.0);
  frame.convertTo(noisy, CV_16SC3);
  noisy += noise;
  noisy.convertTo(frame, CV_8UC3);
  return frame;
}

// The whole-image re-detection pads the frame so that a target at the border fits a template. The
// padding must not look like anything: a border of one colour put a step edge along the image's
// edges, which matched the can's side as well as the can (scores of 0.6-0.9 at the border in
// stress_pringles episodes, the can in full view). Without the can the frame holds no match;
// with the can elsewhere, the re-detection finds it.
TEST(SiameseTracker, RedetectTakesNothingAtTheImageBorderForTheTarget) {
  cv::RNG rng(7);
  SiameseTracker tracker = make_tracker();
  const cv::Point2d start(300.0, 250.0);
  const cv::Rect2d box(start.x - 20.0, start.y - 60.0, 40.0, 120.0);
  tracker.initialize(table_frame(start, true, rng), box);
  const SiameseResult empty = tracker.redetect(table_frame(start, false, rng));
  EXPECT_LT(empty.score, tracker.config().score_threshold) << "matched at " << centre_of(empty.box);
  const cv::Point2d moved(420.0, 300.0);
  const SiameseResult found = tracker.redetect(table_frame(moved, true, rng));
  EXPECT_GE(found.score, tracker.config().score_threshold);
  EXPECT_LE(distance_px(centre_of(found.box), moved), 4.0);
  std::printf("without the can: %.2f at (%.0f, %.0f); the can: %.2f\n", empty.score, centre_of(empty.box).x,
              centre_of(empty.box).y, found.score);
}

// Removing the target drops the score below the threshold, and the box is held
TEST(SiameseTracker, ScoreDropsWhenTargetRemoved) {
  const SyntheticScene scene;
  SiameseTracker tracker = make_tracker();
  const cv::Point2d centre(400.0, 260.0);
  tracker.initialize(scene.render(centre), scene.box(centre));
  SiameseResult with_target;
  for (int frame = 1; frame <= 5; ++frame) with_target = tracker.track(scene.render(centre));
  const SiameseResult without = tracker.track(scene.render(centre, 1.0, false));
  EXPECT_GT(with_target.score, 0.8);
  EXPECT_LT(without.score, tracker.config().score_threshold);
  EXPECT_LT(without.score, 0.5 * with_target.score);
  EXPECT_LE(distance_px(centre_of(without.box), centre_of(with_target.box)), 1e-9);
}

// A prior box (the kinematic map's guess) lets the tracker follow a jump beyond the search region
TEST(SiameseTracker, PriorBoxRecentresTheSearch) {
  const SyntheticScene scene;
  SiameseTracker tracker = make_tracker();
  cv::Point2d centre(300.0, 240.0);
  tracker.initialize(scene.render(centre), scene.box(centre));
  centre += cv::Point2d(140.0, 0.0);
  const cv::Rect2d prior = scene.box(centre + cv::Point2d(6.0, -5.0));
  const SiameseResult r = tracker.track(scene.render(centre), prior);
  EXPECT_GE(r.score, tracker.config().score_threshold);
  EXPECT_LE(distance_px(centre_of(r.box), centre), 2.0);
}

}  // namespace
}  // namespace thorgrasp::perception
