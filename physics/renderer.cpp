#include "physics/renderer.hpp"

// GL entry points come straight from GLVND's libOpenGL; no loader is needed
#define GL_GLEXT_PROTOTYPES
#include <GL/gl.h>
#include <GL/glext.h>

// EGL without X11 headers (their macros clash with ordinary names)
#define EGL_NO_X11
#include <EGL/egl.h>
#include <EGL/eglext.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <limits>
#include <map>
#include <optional>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace thorgrasp::physics {

namespace {

/// Near clipping plane (m): nearer than this nothing is drawn, not even colour. Kept well inside
/// the usual min_range so that surfaces too close for depth still show in the colour image.
constexpr double kNearPlaneMax_m = 0.01;
/// Far clipping plane (m) at least this far; surfaces beyond max_range still show in colour.
constexpr double kFarPlaneMin_m = 100.0;
/// Largest segment id magnitude (the documented range of DrawItem::segment_id).
constexpr std::int32_t kMaxSegmentId = 1 << 24;
/// Strength of the fake environment reflection added to reflective surfaces.
constexpr float kEnvironmentStrength = 0.12f;

/// Hex form of an EGL or GL error code.
std::string hex_code(unsigned code) {
  char buffer[16];
  std::snprintf(buffer, sizeof buffer, "0x%04X", code);
  return buffer;
}

/// Name and code of an EGL error, e.g. "EGL_BAD_MATCH (0x3009)".
std::string egl_error_text(EGLint code) {
  static constexpr std::pair<EGLint, const char*> kNames[] = {
      {EGL_SUCCESS, "EGL_SUCCESS"},
      {EGL_NOT_INITIALIZED, "EGL_NOT_INITIALIZED"},
      {EGL_BAD_ACCESS, "EGL_BAD_ACCESS"},
      {EGL_BAD_ALLOC, "EGL_BAD_ALLOC"},
      {EGL_BAD_ATTRIBUTE, "EGL_BAD_ATTRIBUTE"},
      {EGL_BAD_CONFIG, "EGL_BAD_CONFIG"},
      {EGL_BAD_CONTEXT, "EGL_BAD_CONTEXT"},
      {EGL_BAD_CURRENT_SURFACE, "EGL_BAD_CURRENT_SURFACE"},
      {EGL_BAD_DISPLAY, "EGL_BAD_DISPLAY"},
      {EGL_BAD_MATCH, "EGL_BAD_MATCH"},
      {EGL_BAD_NATIVE_PIXMAP, "EGL_BAD_NATIVE_PIXMAP"},
      {EGL_BAD_NATIVE_WINDOW, "EGL_BAD_NATIVE_WINDOW"},
      {EGL_BAD_PARAMETER, "EGL_BAD_PARAMETER"},
      {EGL_BAD_SURFACE, "EGL_BAD_SURFACE"},
      {EGL_CONTEXT_LOST, "EGL_CONTEXT_LOST"},
  };
  for (const auto& [value, name] : kNames) {
    if (value == code) return std::string(name) + " (" + hex_code(static_cast<unsigned>(code)) + ")";
  }
  return "EGL error " + hex_code(static_cast<unsigned>(code));
}

/// The EGL device the user asked for: THORGRASP_EGL_DEVICE (set by --egl-device), else none.
std::optional<int> requested_egl_device() {
  const char* value = std::getenv("THORGRASP_EGL_DEVICE");
  if (value == nullptr || *value == '\0') return std::nullopt;
  char* end = nullptr;
  const long device = std::strtol(value, &end, 10);
  if (*end != '\0' || device < 0 || device > 255) {
    throw std::invalid_argument(std::string("THORGRASP_EGL_DEVICE must be a device index (0, 1, ...), got '") + value + "'");
  }
  return static_cast<int>(device);
}

/// Throws with the pending GL error, if any, naming the step that caused it.
void check_gl(const char* step) {
  const GLenum code = glGetError();
  if (code != GL_NO_ERROR) {
    throw std::runtime_error(std::string("OpenGL error ") + hex_code(code) + " in " + step);
  }
}

/// True when the space-separated extension list contains `name`.
bool has_extension(const char* list, const char* name) {
  if (list == nullptr) return false;
  const std::size_t length = std::strlen(name);
  for (const char* p = list; (p = std::strstr(p, name)) != nullptr; p += length) {
    const bool starts = p == list || p[-1] == ' ';
    const bool ends = p[length] == ' ' || p[length] == '\0';
    if (starts && ends) return true;
  }
  return false;
}

// Vertex stage: item -> camera frame (scale included) -> clip space; camera-frame position and
// normal go on to the fragment stage
constexpr const char* kVertexShader = R"(#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec2 a_uv;
uniform mat4 u_cam_from_item;
uniform mat3 u_normal_cam_from_item;
uniform mat4 u_clip_from_cam;
out vec3 v_position_cam;
out vec3 v_normal_cam;
out vec2 v_uv;
void main() {
  vec4 p_cam = u_cam_from_item * vec4(a_position, 1.0);
  v_position_cam = p_cam.xyz;
  v_normal_cam = u_normal_cam_from_item * a_normal;
  v_uv = a_uv;
  gl_Position = u_clip_from_cam * p_cam;
}
)";

// Fragment stage: two-sided ambient + Lambert; with REFLECTIVE also Phong and a faint sky
// reflection, with TEXTURED a texture; linear depth (0 outside the range) and the segment id.
// One program per (reflective, textured) variant: a matte untextured surface, most of every image,
// pays for neither branch.
constexpr const char* kFragmentShaderBody = R"(
in vec3 v_position_cam;
in vec3 v_normal_cam;
in vec2 v_uv;
uniform vec3 u_color;
uniform sampler2D u_texture;
uniform vec3 u_to_light_cam;
uniform vec3 u_up_cam;
uniform float u_ambient;
uniform float u_diffuse;
uniform float u_specular;
uniform float u_shininess;
uniform float u_environment;
uniform float u_min_range;
uniform float u_max_range;
uniform int u_segment_id;
layout(location = 0) out vec4 o_color;
layout(location = 1) out float o_depth;
layout(location = 2) out int o_segment;
void main() {
  vec3 n = normalize(v_normal_cam);
#ifdef REFLECTIVE
  vec3 to_eye = normalize(-v_position_cam);
  if (dot(n, to_eye) < 0.0) n = -n;
#else
  if (dot(n, v_position_cam) > 0.0) n = -n;
#endif
  vec3 base = u_color;
#ifdef TEXTURED
  base *= texture(u_texture, vec2(v_uv.x, 1.0 - v_uv.y)).rgb;
#endif
  vec3 c = base * (u_ambient + u_diffuse * max(dot(n, u_to_light_cam), 0.0));
#ifdef REFLECTIVE
  vec3 mirrored_light = reflect(-u_to_light_cam, n);
  c += vec3(u_specular * pow(max(dot(mirrored_light, to_eye), 0.0), u_shininess));
  vec3 mirrored_view = reflect(-to_eye, n);
  c += vec3(u_environment * (0.5 + 0.5 * dot(mirrored_view, u_up_cam)));
#endif
  o_color = vec4(c, 1.0);
  float z = v_position_cam.z;
  o_depth = (z >= u_min_range && z <= u_max_range) ? z : 0.0;
  o_segment = u_segment_id;
}
)";

/// The fragment shader of one variant.
std::string fragment_shader(bool reflective, bool textured) {
  std::string source = "#version 330 core\n";
  if (reflective) source += "#define REFLECTIVE\n";
  if (textured) source += "#define TEXTURED\n";
  return source + kFragmentShaderBody;
}

/// Compiles one shader stage; throws with the compiler log.
GLuint compile_shader(GLenum stage, const char* source) {
  const GLuint shader = glCreateShader(stage);
  glShaderSource(shader, 1, &source, nullptr);
  glCompileShader(shader);
  GLint ok = GL_FALSE;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (ok != GL_TRUE) {
    char log[2048] = {};
    glGetShaderInfoLog(shader, sizeof log, nullptr, log);
    glDeleteShader(shader);
    throw std::runtime_error(std::string("shader compilation failed: ") + log);
  }
  return shader;
}

/// Projection from the camera frame (x right, y down, z forward) to clip space such that window
/// pixel (u, v) has its centre at fx x/z + cx, fy y/z + cy, and glReadPixels row 0 is image row 0.
Eigen::Matrix4d clip_from_cam(const perception::CameraIntrinsics& K, double near_m, double far_m) {
  const double w = K.width;
  const double h = K.height;
  Eigen::Matrix4d P = Eigen::Matrix4d::Zero();
  P(0, 0) = 2.0 * K.fx / w;
  P(0, 2) = 2.0 * (K.cx + 0.5) / w - 1.0;
  P(1, 1) = 2.0 * K.fy / h;
  P(1, 2) = 2.0 * (K.cy + 0.5) / h - 1.0;
  P(2, 2) = (far_m + near_m) / (far_m - near_m);
  P(2, 3) = -2.0 * far_m * near_m / (far_m - near_m);
  P(3, 2) = 1.0;
  return P;
}

/// Clears the bound framebuffer's targets: colour black, linear depth 0 (no return), id 0, z-buffer far.
void clear_targets() {
  const GLfloat black[] = {0.0f, 0.0f, 0.0f, 1.0f};
  const GLfloat no_return[] = {0.0f, 0.0f, 0.0f, 0.0f};
  const GLint background[] = {0, 0, 0, 0};
  const GLfloat far_depth = 1.0f;
  glClearBufferfv(GL_COLOR, 0, black);
  glClearBufferfv(GL_COLOR, 1, no_return);
  glClearBufferiv(GL_COLOR, 2, background);
  glClearBufferfv(GL_DEPTH, 0, &far_depth);
}

/// A mesh resident on the GPU: interleaved position, normal, uv and 32-bit indices.
struct GpuMesh {
  GLuint vao = 0;
  GLuint vbo = 0;
  GLuint ebo = 0;
  GLsizei index_count = 0;
  Eigen::Vector3d centre_item = Eigen::Vector3d::Zero();  ///< of a sphere around every vertex
  double radius = std::numeric_limits<double>::infinity();  ///< infinite: never culled
};

/// Whether an item can put no fragment into the image: the sphere around its mesh lies wholly beyond
/// one of the six planes of the clip volume (|x|, |y|, |z| <= w with `P`, which the GPU clips
/// against), with a margin of a millimetre and a hundredth of the radius for the GPU's float
/// arithmetic. Such an item is not drawn; every image stays what drawing it gives.
bool outside_view(const Eigen::Matrix4d& P, const Eigen::Isometry3d& T_cam_item, const Eigen::Vector3d& scale,
                  const GpuMesh& mesh) {
  if (!std::isfinite(mesh.radius) || !scale.allFinite()) return false;
  const Eigen::Vector3d centre = T_cam_item * scale.cwiseProduct(mesh.centre_item);
  const double reach = mesh.radius * scale.cwiseAbs().maxCoeff() * 1.01 + 1e-3;
  for (int axis = 0; axis < 3; ++axis) {
    for (const double side : {-1.0, 1.0}) {
      const Eigen::Vector4d plane = P.row(3) + side * P.row(axis);  // inside: plane . (p, 1) >= 0
      if (plane.head<3>().dot(centre) + plane[3] < -reach * plane.head<3>().norm()) return true;
    }
  }
  return false;
}

/// Offscreen targets for one resolution: colour, linear depth, segment id, depth test buffer.
struct Framebuffer {
  GLuint fbo = 0;
  GLuint color_rb = 0;
  GLuint depth_rb = 0;
  GLuint segment_rb = 0;
  GLuint depth_test_rb = 0;
};

/// Copies all four targets of `from` into `to` (the same size and formats: a plain copy, no
/// filtering), one colour attachment at a time, then the depth-test buffer; `to` draws into all
/// three colour attachments again afterwards.
void copy_targets(const Framebuffer& from, const Framebuffer& to, int width, int height) {
  glBindFramebuffer(GL_READ_FRAMEBUFFER, from.fbo);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, to.fbo);
  const GLenum all[] = {GL_COLOR_ATTACHMENT0, GL_COLOR_ATTACHMENT1, GL_COLOR_ATTACHMENT2};
  for (int i = 0; i < 3; ++i) {
    GLenum one[] = {GL_NONE, GL_NONE, GL_NONE};
    one[i] = all[i];
    glReadBuffer(all[i]);
    glDrawBuffers(3, one);
    glBlitFramebuffer(0, 0, width, height, 0, 0, width, height, GL_COLOR_BUFFER_BIT, GL_NEAREST);
  }
  glBlitFramebuffer(0, 0, width, height, 0, 0, width, height, GL_DEPTH_BUFFER_BIT, GL_NEAREST);
  glDrawBuffers(3, all);
}

/// The fixed items as one camera saw them: what identifies the view, and its buffers once drawn.
struct KeptBackground {
  std::vector<double> key;          ///< camera, light and fixed items, bit for bit (background_key)
  int renders = 0;                  ///< renders with this key so far
  std::optional<Framebuffer> fb;    ///< the fixed items alone, drawn at the key's second render
};

/// Everything that decides the fixed items' images: the camera, the light and each fixed item.
std::vector<double> background_key(const perception::CameraModel& camera, const Light& light,
                                   std::span<const DrawItem> items) {
  const perception::CameraIntrinsics& K = camera.K;
  std::vector<double> key{static_cast<double>(K.width), static_cast<double>(K.height), K.fx, K.fy, K.cx, K.cy,
                          camera.min_range_m, camera.max_range_m};
  const auto append = [&key](const auto& matrix) {
    for (Eigen::Index i = 0; i < matrix.size(); ++i) key.push_back(static_cast<double>(matrix.data()[i]));
  };
  append(camera.T_world_cam.matrix());
  append(light.direction_world);
  key.insert(key.end(), {light.ambient, light.diffuse, light.specular, light.shininess});
  for (const DrawItem& item : items) {
    if (!item.fixed) continue;
    key.insert(key.end(), {static_cast<double>(item.mesh), static_cast<double>(item.segment_id),
                           static_cast<double>(item.material.texture),
                           item.material.surface == Surface::Reflective ? 1.0 : 0.0});
    append(item.T_world_item.matrix());
    append(item.scale);
    append(item.material.color_rgb);
  }
  return key;
}


/// Uniform locations of a shader program.
struct Uniforms {
  GLint cam_from_item = -1;
  GLint normal_cam_from_item = -1;
  GLint clip_from_cam = -1;
  GLint color = -1;
  GLint texture = -1;
  GLint to_light_cam = -1;
  GLint up_cam = -1;
  GLint ambient = -1;
  GLint diffuse = -1;
  GLint specular = -1;
  GLint shininess = -1;
  GLint environment = -1;
  GLint min_range = -1;
  GLint max_range = -1;
  GLint segment_id = -1;
};

/// A linked shader program and its uniforms.
struct Program {
  GLuint id = 0;
  Uniforms uniforms;
};

}  // namespace

struct Renderer::Impl {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  std::string platform;  ///< "EGL device N (hardware|software)" or "EGL surfaceless"
  std::string gl_renderer;
  std::array<Program, 4> programs;  ///< by variant: 2 * reflective + textured
  std::vector<GpuMesh> meshes;
  std::vector<GLuint> textures;
  std::map<std::pair<int, int>, Framebuffer> framebuffers;  ///< by (width, height)
  std::deque<KeptBackground> backgrounds;                   ///< the latest cameras' fixed items, newest last
  static constexpr std::size_t kKeptBackgrounds = 4;
  cv::Mat readback_rgba;  ///< the colour buffer as read back, before its reordering to BGR

  // Releases GL objects and the context. The display is not terminated: EGL hands every Renderer
  // of the process the same display, and eglTerminate would destroy their contexts too.
  ~Impl() {
    if (context == EGL_NO_CONTEXT) return;
    if (eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context) == EGL_TRUE) {
      for (const GpuMesh& m : meshes) {
        glDeleteVertexArrays(1, &m.vao);
        glDeleteBuffers(1, &m.vbo);
        glDeleteBuffers(1, &m.ebo);
      }
      if (!textures.empty()) glDeleteTextures(static_cast<GLsizei>(textures.size()), textures.data());
      for (const auto& [size, fb] : framebuffers) delete_framebuffer(fb);
      for (const KeptBackground& kept : backgrounds) {
        if (kept.fb) delete_framebuffer(*kept.fb);
      }
      for (const Program& program : programs) {
        if (program.id != 0) glDeleteProgram(program.id);
      }
    }
    eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    eglDestroyContext(display, context);
  }

  /// Tries each EGL device, then Mesa's surfaceless platform; throws listing every failure.
  void open_context() {
    const char* client_extensions = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
    auto get_platform_display =
        reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
    if (get_platform_display == nullptr || !has_extension(client_extensions, "EGL_EXT_platform_base")) {
      throw std::runtime_error("EGL: eglGetPlatformDisplayEXT unavailable (" + egl_error_text(eglGetError()) + ")");
    }
    std::string failures;

    // Device platform: hardware devices first, then software ones (llvmpipe), each in turn; or
    // only the device the user named
    auto query_devices = reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
    auto query_device_string =
        reinterpret_cast<PFNEGLQUERYDEVICESTRINGEXTPROC>(eglGetProcAddress("eglQueryDeviceStringEXT"));
    const std::optional<int> chosen = requested_egl_device();
    if (query_devices != nullptr && has_extension(client_extensions, "EGL_EXT_platform_device")) {
      constexpr EGLint kMaxDevices = 16;
      EGLDeviceEXT devices[kMaxDevices];
      EGLint count = 0;
      if (query_devices(kMaxDevices, devices, &count) == EGL_TRUE) {
        const auto software = [&](EGLint i) {
          const char* extensions = query_device_string != nullptr ? query_device_string(devices[i], EGL_EXTENSIONS) : nullptr;
          return has_extension(extensions, "EGL_MESA_device_software");
        };
        if (chosen && *chosen >= count) {
          std::string listed;
          for (EGLint i = 0; i < count; ++i) listed += " " + std::to_string(i) + (software(i) ? " (software)" : " (hardware)");
          throw std::invalid_argument("EGL device " + std::to_string(*chosen) + " requested (--egl-device / THORGRASP_EGL_DEVICE), but there are " +
                                      std::to_string(count) + ":" + (listed.empty() ? " none" : listed));
        }
        std::vector<EGLint> order;
        for (EGLint i = 0; i < count; ++i) {
          if (!software(i)) order.push_back(i);
        }
        for (EGLint i = 0; i < count; ++i) {
          if (software(i)) order.push_back(i);
        }
        if (chosen) order = {*chosen};
        for (const EGLint i : order) {
          const EGLDisplay candidate = get_platform_display(EGL_PLATFORM_DEVICE_EXT, devices[i], nullptr);
          const std::string name = "EGL device " + std::to_string(i) + (software(i) ? " (software)" : " (hardware)");
          if (try_display(candidate, name.c_str(), failures)) return;
        }
        if (chosen) throw std::runtime_error("EGL: the requested device does not work:" + failures);
      } else {
        failures += " eglQueryDevicesEXT: " + egl_error_text(eglGetError()) + ";";
      }
    } else if (chosen) {
      throw std::runtime_error("EGL: an EGL device was requested, but this EGL has no device platform (EGL_EXT_platform_device)");
    }

    // Mesa's surfaceless platform
    if (has_extension(client_extensions, "EGL_MESA_platform_surfaceless")) {
      const EGLDisplay candidate = get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
      if (try_display(candidate, "EGL surfaceless", failures)) return;
    }
    throw std::runtime_error("EGL: no usable display for a headless OpenGL 3.3 core context:" + failures);
  }

  /// Initializes `candidate` and makes a surfaceless 3.3+ core context current on it.
  bool try_display(EGLDisplay candidate, const char* name, std::string& failures) {
    const auto fail = [&](const char* step) {
      failures += std::string(" ") + name + ": " + step + " " + egl_error_text(eglGetError()) + ";";
      return false;
    };
    if (candidate == EGL_NO_DISPLAY) return fail("eglGetPlatformDisplayEXT");
    EGLint major = 0;
    EGLint minor = 0;
    if (eglInitialize(candidate, &major, &minor) != EGL_TRUE) return fail("eglInitialize");
    const char* extensions = eglQueryString(candidate, EGL_EXTENSIONS);
    if (!has_extension(extensions, "EGL_KHR_surfaceless_context")) return fail("no EGL_KHR_surfaceless_context");
    if (eglBindAPI(EGL_OPENGL_API) != EGL_TRUE) return fail("eglBindAPI(EGL_OPENGL_API)");

    // A config only where the display needs one
    EGLConfig config = EGL_NO_CONFIG_KHR;
    if (!has_extension(extensions, "EGL_KHR_no_config_context")) {
      const EGLint config_attribs[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_NONE};
      EGLint found = 0;
      if (eglChooseConfig(candidate, config_attribs, &config, 1, &found) != EGL_TRUE || found < 1) {
        return fail("eglChooseConfig");
      }
    }

    // Core profile 3.3 or later, current without a surface
    const EGLint context_attribs[] = {EGL_CONTEXT_MAJOR_VERSION, 3, EGL_CONTEXT_MINOR_VERSION, 3,
                                      EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                      EGL_NONE};
    const EGLContext created = eglCreateContext(candidate, config, EGL_NO_CONTEXT, context_attribs);
    if (created == EGL_NO_CONTEXT) return fail("eglCreateContext");
    if (eglMakeCurrent(candidate, EGL_NO_SURFACE, EGL_NO_SURFACE, created) != EGL_TRUE) {
      fail("eglMakeCurrent");
      eglDestroyContext(candidate, created);
      return false;
    }
    display = candidate;
    context = created;
    platform = name;
    const auto* renderer_name = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
    gl_renderer = renderer_name != nullptr ? renderer_name : "unknown renderer";
    return true;
  }

  /// Links the program of every variant and looks up its uniforms.
  void build_programs() {
    for (int variant = 0; variant < static_cast<int>(programs.size()); ++variant) {
      programs[variant] = build_program(fragment_shader(variant / 2 == 1, variant % 2 == 1));
    }
    check_gl("building the shader programs");
  }

  /// Links one program from the vertex stage and `fragment_source`.
  static Program build_program(const std::string& fragment_source) {
    const GLuint vs = compile_shader(GL_VERTEX_SHADER, kVertexShader);
    GLuint fs = 0;
    try {
      fs = compile_shader(GL_FRAGMENT_SHADER, fragment_source.c_str());
    } catch (...) {
      glDeleteShader(vs);
      throw;
    }
    Program program;
    program.id = glCreateProgram();
    glAttachShader(program.id, vs);
    glAttachShader(program.id, fs);
    glLinkProgram(program.id);
    glDeleteShader(vs);
    glDeleteShader(fs);
    GLint ok = GL_FALSE;
    glGetProgramiv(program.id, GL_LINK_STATUS, &ok);
    if (ok != GL_TRUE) {
      char log[2048] = {};
      glGetProgramInfoLog(program.id, sizeof log, nullptr, log);
      glDeleteProgram(program.id);
      throw std::runtime_error(std::string("shader link failed: ") + log);
    }
    const auto at = [&](const char* name) { return glGetUniformLocation(program.id, name); };
    program.uniforms = {.cam_from_item = at("u_cam_from_item"),
                        .normal_cam_from_item = at("u_normal_cam_from_item"),
                        .clip_from_cam = at("u_clip_from_cam"),
                        .color = at("u_color"),
                        .texture = at("u_texture"),
                        .to_light_cam = at("u_to_light_cam"),
                        .up_cam = at("u_up_cam"),
                        .ambient = at("u_ambient"),
                        .diffuse = at("u_diffuse"),
                        .specular = at("u_specular"),
                        .shininess = at("u_shininess"),
                        .environment = at("u_environment"),
                        .min_range = at("u_min_range"),
                        .max_range = at("u_max_range"),
                        .segment_id = at("u_segment_id")};
    glUseProgram(program.id);
    glUniform1i(program.uniforms.texture, 0);
    return program;
  }

  /// Makes this renderer's context current on the calling thread (several may share a thread).
  void make_current() {
    if (eglGetCurrentContext() == context) return;
    if (eglBindAPI(EGL_OPENGL_API) != EGL_TRUE ||
        eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context) != EGL_TRUE) {
      throw std::runtime_error("EGL: eglMakeCurrent failed: " + egl_error_text(eglGetError()));
    }
  }

  /// The framebuffer for one resolution, created on first use.
  Framebuffer& framebuffer(int width, int height) {
    const auto found = framebuffers.find({width, height});
    if (found != framebuffers.end()) return found->second;
    return framebuffers.emplace(std::pair{width, height}, make_framebuffer(width, height)).first->second;
  }

  static void delete_framebuffer(const Framebuffer& fb) {
    glDeleteFramebuffers(1, &fb.fbo);
    const GLuint rbs[] = {fb.color_rb, fb.depth_rb, fb.segment_rb, fb.depth_test_rb};
    glDeleteRenderbuffers(4, rbs);
  }

  /// The kept background of `key`, its render counted; a new key replaces the oldest of four.
  KeptBackground& background(std::vector<double> key) {
    auto found = std::find_if(backgrounds.begin(), backgrounds.end(),
                              [&](const KeptBackground& kept) { return kept.key == key; });
    if (found == backgrounds.end()) {
      if (backgrounds.size() == kKeptBackgrounds) {
        if (backgrounds.front().fb) delete_framebuffer(*backgrounds.front().fb);
        backgrounds.pop_front();
      }
      backgrounds.push_back(KeptBackground{std::move(key), 0, std::nullopt});
      found = std::prev(backgrounds.end());
    }
    ++found->renders;
    return *found;
  }

  /// A framebuffer of one resolution with all four targets.
  static Framebuffer make_framebuffer(int width, int height) {
    // Renderbuffers: RGBA8 colour, R32F linear depth, R32I segment id, 32F depth for the depth test
    Framebuffer fb;
    GLuint rbs[4];
    glGenRenderbuffers(4, rbs);
    fb.color_rb = rbs[0];
    fb.depth_rb = rbs[1];
    fb.segment_rb = rbs[2];
    fb.depth_test_rb = rbs[3];
    glBindRenderbuffer(GL_RENDERBUFFER, fb.color_rb);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width, height);
    glBindRenderbuffer(GL_RENDERBUFFER, fb.depth_rb);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_R32F, width, height);
    glBindRenderbuffer(GL_RENDERBUFFER, fb.segment_rb);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_R32I, width, height);
    glBindRenderbuffer(GL_RENDERBUFFER, fb.depth_test_rb);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT32F, width, height);

    // Attach them and route fragment outputs 0, 1 and 2
    glGenFramebuffers(1, &fb.fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, fb.fbo);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, fb.color_rb);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT1, GL_RENDERBUFFER, fb.depth_rb);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT2, GL_RENDERBUFFER, fb.segment_rb);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, fb.depth_test_rb);
    const GLenum draw_buffers[] = {GL_COLOR_ATTACHMENT0, GL_COLOR_ATTACHMENT1, GL_COLOR_ATTACHMENT2};
    glDrawBuffers(3, draw_buffers);
    const GLenum status = glCheckFramebufferStatus(GL_FRAMEBUFFER);
    if (status != GL_FRAMEBUFFER_COMPLETE) {
      glBindFramebuffer(GL_FRAMEBUFFER, 0);
      glDeleteFramebuffers(1, &fb.fbo);
      glDeleteRenderbuffers(4, rbs);
      throw std::runtime_error("OpenGL framebuffer " + std::to_string(width) + "x" + std::to_string(height) +
                               " incomplete: status " + hex_code(status));
    }
    check_gl("creating the framebuffer");
    return fb;
  }
};

// Set up after Impl exists, so that its destructor releases whatever a failing step left behind
Renderer::Renderer() : impl_(std::make_unique<Impl>()) {
  impl_->open_context();
  impl_->build_programs();
}

Renderer::~Renderer() = default;

int Renderer::add_mesh(const TriangleMesh& mesh) {
  // Validate the mesh before anything reaches the GPU
  const std::size_t n = mesh.positions.size();
  if (n == 0 || mesh.indices.empty() || mesh.indices.size() % 3 != 0) {
    throw std::runtime_error("add_mesh: the mesh needs vertices and a multiple of three indices");
  }
  if (mesh.normals.size() != n || (!mesh.uvs.empty() && mesh.uvs.size() != n)) {
    throw std::runtime_error("add_mesh: normals (and uvs, if any) must match the vertex count");
  }
  if (*std::max_element(mesh.indices.begin(), mesh.indices.end()) >= n) {
    throw std::runtime_error("add_mesh: an index points past the last vertex");
  }
  impl_->make_current();

  // Interleave position, normal, uv
  std::vector<float> vertices;
  vertices.reserve(8 * n);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2f uv = mesh.uvs.empty() ? Eigen::Vector2f::Zero() : mesh.uvs[i];
    vertices.insert(vertices.end(), {mesh.positions[i].x(), mesh.positions[i].y(), mesh.positions[i].z(),
                                     mesh.normals[i].x(), mesh.normals[i].y(), mesh.normals[i].z(), uv.x(), uv.y()});
  }

  // Upload into a VAO with its buffers
  GpuMesh gpu;
  glGenVertexArrays(1, &gpu.vao);
  glGenBuffers(1, &gpu.vbo);
  glGenBuffers(1, &gpu.ebo);
  impl_->meshes.push_back(gpu);
  glBindVertexArray(gpu.vao);
  glBindBuffer(GL_ARRAY_BUFFER, gpu.vbo);
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(vertices.size() * sizeof(float)), vertices.data(),
               GL_STATIC_DRAW);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, gpu.ebo);
  glBufferData(GL_ELEMENT_ARRAY_BUFFER, static_cast<GLsizeiptr>(mesh.indices.size() * sizeof(std::uint32_t)),
               mesh.indices.data(), GL_STATIC_DRAW);
  constexpr GLsizei kStride = 8 * sizeof(float);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, kStride, reinterpret_cast<const void*>(0));
  glEnableVertexAttribArray(1);
  glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, kStride, reinterpret_cast<const void*>(3 * sizeof(float)));
  glEnableVertexAttribArray(2);
  glVertexAttribPointer(2, 2, GL_FLOAT, GL_FALSE, kStride, reinterpret_cast<const void*>(6 * sizeof(float)));
  glBindVertexArray(0);
  GpuMesh& kept = impl_->meshes.back();
  kept.index_count = static_cast<GLsizei>(mesh.indices.size());
  const auto [low, high] = bounds(mesh);
  kept.centre_item = 0.5 * (low + high);
  double radius = 0.0;
  for (const Eigen::Vector3f& p : mesh.positions) radius = std::max(radius, (p.cast<double>() - kept.centre_item).norm());
  kept.radius = kept.centre_item.allFinite() && std::isfinite(radius) ? radius : std::numeric_limits<double>::infinity();
  check_gl("add_mesh");
  return static_cast<int>(impl_->meshes.size()) - 1;
}

int Renderer::add_texture(const cv::Mat& bgr) {
  if (bgr.empty() || bgr.type() != CV_8UC3) throw std::runtime_error("add_texture: expected a non-empty CV_8UC3 image");
  impl_->make_current();
  const cv::Mat pixels = bgr.isContinuous() ? bgr : bgr.clone();

  // Upload with mipmaps; image row 0 becomes texture row 0 (the shader samples with v flipped)
  GLuint id = 0;
  glGenTextures(1, &id);
  impl_->textures.push_back(id);
  glBindTexture(GL_TEXTURE_2D, id);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB8, pixels.cols, pixels.rows, 0, GL_BGR, GL_UNSIGNED_BYTE, pixels.data);
  glGenerateMipmap(GL_TEXTURE_2D);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_REPEAT);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_REPEAT);
  check_gl("add_texture");
  return static_cast<int>(impl_->textures.size()) - 1;
}

RenderOutput Renderer::render(const perception::CameraModel& camera, std::span<const DrawItem> items,
                              const Light& light, double stamp_s, RenderImages images) {
  // Check the inputs before touching GL state
  const perception::CameraIntrinsics& K = camera.K;
  if (const std::string problem = perception::intrinsics_problem(K); !problem.empty()) {
    throw std::runtime_error("render: bad intrinsics: " + problem);
  }
  if (!(camera.min_range_m > 0.0) || !(camera.max_range_m > camera.min_range_m)) {
    throw std::runtime_error("render: need 0 < min_range_m < max_range_m");
  }
  for (const DrawItem& item : items) {
    if (item.mesh < 0 || item.mesh >= static_cast<int>(impl_->meshes.size())) {
      throw std::runtime_error("render: unknown mesh id " + std::to_string(item.mesh));
    }
    if (item.material.texture >= static_cast<int>(impl_->textures.size()) || item.material.texture < -1) {
      throw std::runtime_error("render: unknown texture id " + std::to_string(item.material.texture));
    }
    if (std::abs(item.segment_id) > kMaxSegmentId) {
      throw std::runtime_error("render: segment id " + std::to_string(item.segment_id) + " beyond +-2^24");
    }
  }
  impl_->make_current();

  // Fixed state
  const Framebuffer& fb = impl_->framebuffer(K.width, K.height);
  glViewport(0, 0, K.width, K.height);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glDepthMask(GL_TRUE);
  glDisable(GL_CULL_FACE);  // the image-down projection mirrors the winding
  glDisable(GL_BLEND);

  // Per-frame uniforms of every variant: projection, light and range in the camera frame
  const double near_m = std::min(kNearPlaneMax_m, 0.5 * camera.min_range_m);
  const double far_m = std::max(kFarPlaneMin_m, 2.0 * camera.max_range_m);
  const Eigen::Isometry3d T_cam_world = camera.T_world_cam.inverse();
  const Eigen::Matrix4d P_double = clip_from_cam(K, near_m, far_m);
  const Eigen::Matrix4f P = P_double.cast<float>();
  const Eigen::Vector3f to_light_cam = (-(T_cam_world.linear() * light.direction_world)).normalized().cast<float>();
  const Eigen::Vector3f up_cam = (T_cam_world.linear() * Eigen::Vector3d::UnitZ()).cast<float>();
  for (const Program& program : impl_->programs) {
    const Uniforms& u = program.uniforms;
    glUseProgram(program.id);
    glUniformMatrix4fv(u.clip_from_cam, 1, GL_FALSE, P.data());
    glUniform3fv(u.to_light_cam, 1, to_light_cam.data());
    glUniform3fv(u.up_cam, 1, up_cam.data());
    glUniform1f(u.ambient, light.ambient);
    glUniform1f(u.diffuse, light.diffuse);
    glUniform1f(u.specular, light.specular);
    glUniform1f(u.shininess, light.shininess);
    glUniform1f(u.environment, kEnvironmentStrength);
    glUniform1f(u.min_range, static_cast<float>(camera.min_range_m));
    glUniform1f(u.max_range, static_cast<float>(camera.max_range_m));
  }
  glActiveTexture(GL_TEXTURE0);

  // One draw call per item, in the caller's order, with its material's variant; the normal matrix
  // is the inverse transpose of rotation * scale
  int current_variant = -1;
  const auto draw = [&](const DrawItem& item) {
    const GpuMesh& mesh = impl_->meshes[item.mesh];
    const Eigen::Isometry3d T_cam_item = T_cam_world * item.T_world_item;
    if (outside_view(P_double, T_cam_item, item.scale, mesh)) return;
    const bool textured = item.material.texture >= 0;
    const int variant = 2 * (item.material.surface == Surface::Reflective ? 1 : 0) + (textured ? 1 : 0);
    if (variant != current_variant) glUseProgram(impl_->programs[variant].id);
    current_variant = variant;
    const Uniforms& u = impl_->programs[variant].uniforms;
    Eigen::Matrix4d cam_from_item = T_cam_item.matrix();
    cam_from_item.topLeftCorner<3, 3>() = T_cam_item.linear() * item.scale.asDiagonal();
    const Eigen::Matrix3f normal_matrix =
        (T_cam_item.linear() * item.scale.cwiseInverse().asDiagonal()).cast<float>();
    const Eigen::Matrix4f M = cam_from_item.cast<float>();
    glUniformMatrix4fv(u.cam_from_item, 1, GL_FALSE, M.data());
    glUniformMatrix3fv(u.normal_cam_from_item, 1, GL_FALSE, normal_matrix.data());
    glUniform3fv(u.color, 1, item.material.color_rgb.data());
    if (textured) glBindTexture(GL_TEXTURE_2D, impl_->textures[item.material.texture]);
    glUniform1i(u.segment_id, item.segment_id);
    glBindVertexArray(mesh.vao);
    glDrawElements(GL_TRIANGLES, mesh.index_count, GL_UNSIGNED_INT, nullptr);
  };

  // The fixed items from their kept buffers where this camera saw them before, then the rest; or
  // everything in the caller's order
  const bool any_fixed = std::any_of(items.begin(), items.end(), [](const DrawItem& item) { return item.fixed; });
  KeptBackground* kept = any_fixed ? &impl_->background(background_key(camera, light, items)) : nullptr;
  if (kept != nullptr && kept->renders >= 2) {
    if (!kept->fb) {
      kept->fb = Impl::make_framebuffer(K.width, K.height);
      glBindFramebuffer(GL_FRAMEBUFFER, kept->fb->fbo);
      clear_targets();
      for (const DrawItem& item : items) {
        if (item.fixed) draw(item);
      }
    }
    copy_targets(*kept->fb, fb, K.width, K.height);
    glBindFramebuffer(GL_FRAMEBUFFER, fb.fbo);
    for (const DrawItem& item : items) {
      if (!item.fixed) draw(item);
    }
  } else {
    glBindFramebuffer(GL_FRAMEBUFFER, fb.fbo);
    clear_targets();
    for (const DrawItem& item : items) draw(item);
  }
  glBindVertexArray(0);

  // Read back what was asked for: colour in BGR order, metric depth and ids straight into the
  // images. The colour comes as the buffer holds it, RGBA, and is reordered here: the same bytes,
  // in half the time of asking the driver for BGR (its per-pixel conversion, on llvmpipe).
  RenderOutput out;
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  if (has(images, RenderImages::Colour)) {
    cv::Mat& rgba = impl_->readback_rgba;
    rgba.create(K.height, K.width, CV_8UC4);
    glReadBuffer(GL_COLOR_ATTACHMENT0);
    glReadPixels(0, 0, K.width, K.height, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data);
    out.frame.rgb.create(K.height, K.width, CV_8UC3);
    cv::cvtColor(rgba, out.frame.rgb, cv::COLOR_RGBA2BGR);
  }
  if (has(images, RenderImages::Depth)) {
    out.frame.depth_m.create(K.height, K.width, CV_32FC1);
    glReadBuffer(GL_COLOR_ATTACHMENT1);
    glReadPixels(0, 0, K.width, K.height, GL_RED, GL_FLOAT, out.frame.depth_m.data);
  }
  if (has(images, RenderImages::Segmentation)) {
    out.segmentation.create(K.height, K.width, CV_32SC1);
    glReadBuffer(GL_COLOR_ATTACHMENT2);
    glReadPixels(0, 0, K.width, K.height, GL_RED_INTEGER, GL_INT, out.segmentation.data);
  }
  check_gl("render");
  out.frame.stamp_s = stamp_s;
  out.frame.camera = camera;
  return out;
}

std::string Renderer::description() const { return impl_->platform + " / " + impl_->gl_renderer; }

}  // namespace thorgrasp::physics
