#pragma once
// Headless OpenGL renderer (EGL, no window, no X server) for the simulated RGB-D cameras.
//
// Renders colour with Lambert + Phong shading, metric depth along the optical axis (0 = no return,
// never the raw z-buffer) and an instance-segmentation image (for evaluation only).

#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <span>
#include <string>

#include "perception/rgbd_frame.hpp"
#include "physics/mesh.hpp"

namespace thorgrasp::physics {

/// How light leaves a surface.
enum class Surface { Matte, Reflective };

/// Appearance of one drawn item.
struct Material {
  Eigen::Vector3f color_rgb{0.7f, 0.7f, 0.7f};  ///< base colour, linear 0..1
  Surface surface = Surface::Matte;             ///< reflective adds a sharp specular highlight
  int texture = -1;                             ///< id from Renderer::add_texture, -1 for none
};

/// One mesh instance to draw.
struct DrawItem {
  int mesh = -1;                                  ///< id from Renderer::add_mesh
  Eigen::Isometry3d T_world_item = Eigen::Isometry3d::Identity();
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();  ///< per-axis scale applied in the item frame
  Material material;
  std::int32_t segment_id = 0;  ///< written into the segmentation image; 0 = background; |id| <= 2^24
  /// Never moves (the table, the floor): for a camera that renders the same fixed items from the
  /// same pose again, the renderer keeps their images and depth and draws only the other items
  /// over them (Renderer::render).
  bool fixed = false;
};

/// A directional light with an ambient term.
struct Light {
  Eigen::Vector3d direction_world{-0.3, 0.2, -1.0};  ///< direction the light travels
  float ambient = 0.35f;                             ///< ambient fraction of the base colour
  float diffuse = 0.75f;                             ///< Lambert fraction
  float specular = 0.9f;                             ///< Phong highlight strength on reflective surfaces
  float shininess = 60.0f;                           ///< Phong exponent on reflective surfaces
};

/// Which images a render reads back (a GPU-to-host copy each; the overview needs colour only).
enum class RenderImages : unsigned { Colour = 1, Depth = 2, Segmentation = 4, All = 7 };
constexpr RenderImages operator|(RenderImages a, RenderImages b) {
  return static_cast<RenderImages>(static_cast<unsigned>(a) | static_cast<unsigned>(b));
}
constexpr bool has(RenderImages set, RenderImages image) {
  return (static_cast<unsigned>(set) & static_cast<unsigned>(image)) != 0;
}

/// What one render returns.
struct RenderOutput {
  perception::RgbdFrame frame;  ///< rgb (BGR, CV_8UC3) and depth_m (CV_32FC1); empty when not asked for
  cv::Mat segmentation;         ///< CV_32SC1 segment id per pixel, 0 where nothing was hit; empty when not asked for
};

/// An EGL context with GPU-resident meshes and textures. Non-copyable; one per thread.
class Renderer {
 public:
  /// Creates the EGL context on the device platform, hardware devices before software ones
  /// (llvmpipe), then on Mesa's surfaceless platform. THORGRASP_EGL_DEVICE=N (what --egl-device N
  /// sets) uses device N only. Throws std::invalid_argument for a device index that does not exist
  /// (listing those that do) and std::runtime_error with the EGL error when nothing works.
  Renderer();
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  /// Uploads a mesh; returns its id.
  int add_mesh(const TriangleMesh& mesh);
  /// Uploads a BGR (CV_8UC3) image as a texture; returns its id. uv (0, 0) samples the image's
  /// bottom-left corner and (1, 1) its top-right (the OBJ convention).
  int add_texture(const cv::Mat& bgr);

  /// Renders the items as seen by `camera`, in their order (front to back is fastest: the depth test
  /// then rejects hidden pixels before they are shaded; the images do not depend on the order).
  /// The frame's camera and stamp are filled in; `images` says which images are read back.
  ///
  /// The fixed items' images are kept: the second render with the same camera, light and fixed
  /// items draws the fixed items alone into buffers the renderer keeps (colour, depth, ids and the
  /// depth test's), and that render and every later one copies them and draws only the moving items
  /// over them (the floor and the table fill most of an image, and llvmpipe shades every pixel on
  /// the CPU). A camera that moves between renders keeps nothing and costs what it did. The images
  /// are those of drawing everything but where a moving and a fixed surface have exactly the same
  /// depth: there the fixed one shows, drawn first. The last four cameras' buffers are kept.
  RenderOutput render(const perception::CameraModel& camera, std::span<const DrawItem> items,
                      const Light& light, double stamp_s = 0.0, RenderImages images = RenderImages::All);

  /// Which EGL platform and GL renderer are in use, e.g.
  /// "EGL device 0 (software) / llvmpipe (LLVM 15.0.6, 256 bits)".
  std::string description() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace thorgrasp::physics
