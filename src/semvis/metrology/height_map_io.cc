#include "semvis/metrology/height_map_io.h"

#include <tiffio.h>

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/image_io.h"

namespace semvis {
namespace {

// ---- TIFF encoding: little-endian baseline TIFF, one strip.

void Put16(std::string& s, std::uint16_t x) {
  s.push_back(static_cast<char>(x & 0xff));
  s.push_back(static_cast<char>(x >> 8));
}
void Put32(std::string& s, std::uint32_t x) {
  for (int k = 0; k < 4; ++k) s.push_back(static_cast<char>((x >> (8 * k)) & 0xff));
}

struct Entry {
  std::uint16_t tag, type;
  std::uint32_t count;
  std::string data;  // the value bytes; stored inline when at most 4 bytes
};

constexpr std::uint16_t kShort = 3, kLong = 4, kAscii = 2, kRational = 5;

Entry ShortEntry(std::uint16_t tag, std::uint16_t value) {
  Entry e{tag, kShort, 1, {}};
  Put16(e.data, value);
  return e;
}
Entry LongEntry(std::uint16_t tag, std::uint32_t value) {
  Entry e{tag, kLong, 1, {}};
  Put32(e.data, value);
  return e;
}
Entry AsciiEntry(std::uint16_t tag, const std::string& text) {
  Entry e{tag, kAscii, static_cast<std::uint32_t>(text.size() + 1), text};
  e.data.push_back('\0');
  return e;
}
// A positive rational with the largest denominator (a power of ten) that keeps the numerator in
// 32 bits.
Entry RationalEntry(std::uint16_t tag, double value) {
  std::uint32_t den = 1;
  while (den < 1000000000u && value * den * 10 < 4.0e9) den *= 10;
  const double num = std::clamp(std::round(value * den), 1.0, 4294967295.0);
  Entry e{tag, kRational, 1, {}};
  Put32(e.data, static_cast<std::uint32_t>(num));
  Put32(e.data, den);
  return e;
}

std::string Description(const HeightMap& map) {
  nlohmann::json t = nlohmann::json::array();
  const Eigen::Matrix4d m = map.plane_from_world.matrix();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) t.push_back(m(r, c));
  }
  nlohmann::json d;
  d["semvis"]["height_map"] = {{"unit", "m"},
                               {"pixel_size_m", map.pixel_size_m},
                               {"x_min_m", map.x_min_m},
                               {"y_max_m", map.y_max_m},
                               {"plane_from_world", t}};
  return d.dump();
}

std::string EncodeFloatTiff(const HeightMap& map) {
  const ImageF32& h = map.height_m;
  const std::uint32_t w = h.width(), rows = h.height();
  const std::uint32_t strip_bytes = w * rows * 4;
  const double per_cm = 0.01 / map.pixel_size_m;
  std::vector<Entry> entries = {LongEntry(256, w),          LongEntry(257, rows),
                                ShortEntry(258, 32),        ShortEntry(259, 1),
                                ShortEntry(262, 1),         AsciiEntry(270, Description(map)),
                                LongEntry(273, 0),  // strip offset, patched below
                                ShortEntry(277, 1),         LongEntry(278, rows),
                                LongEntry(279, strip_bytes), RationalEntry(282, per_cm),
                                RationalEntry(283, per_cm), ShortEntry(284, 1),
                                ShortEntry(296, 3),         AsciiEntry(305, "semvis"),
                                ShortEntry(339, 3)};
  // Header (8) + IFD (2 + 12 n + 4), then out-of-line values (word aligned), then the strip.
  const std::uint32_t ifd_size = 2 + 12 * static_cast<std::uint32_t>(entries.size()) + 4;
  std::uint32_t extra_at = 8 + ifd_size;
  std::string extra;
  std::vector<std::uint32_t> value_offset(entries.size(), 0);
  for (std::size_t k = 0; k < entries.size(); ++k) {
    if (entries[k].data.size() <= 4) continue;
    value_offset[k] = extra_at + static_cast<std::uint32_t>(extra.size());
    extra += entries[k].data;
    if (extra.size() % 2) extra.push_back('\0');
  }
  const std::uint32_t strip_at = extra_at + static_cast<std::uint32_t>(extra.size());
  std::string out("II", 2);
  Put16(out, 42);
  Put32(out, 8);
  Put16(out, static_cast<std::uint16_t>(entries.size()));
  for (std::size_t k = 0; k < entries.size(); ++k) {
    Entry e = entries[k];
    if (e.tag == 273) {
      e.data.clear();
      Put32(e.data, strip_at);
    }
    Put16(out, e.tag);
    Put16(out, e.type);
    Put32(out, e.count);
    if (e.data.size() <= 4) {
      std::string inline_value = e.data;
      inline_value.resize(4, '\0');
      out += inline_value;
    } else {
      Put32(out, value_offset[k]);
    }
  }
  Put32(out, 0);  // no next IFD
  out += extra;
  out.reserve(out.size() + strip_bytes);
  for (std::size_t k = 0; k < h.size(); ++k) {
    std::uint32_t bits;
    std::memcpy(&bits, h.data() + k, 4);
    Put32(out, bits);
  }
  return out;
}

// ---- TIFF decoding through libtiff.

struct TiffError {
  std::string first;
};

int OnError(TIFF*, void* user_data, const char* module, const char* format, va_list args) {
  auto* e = static_cast<TiffError*>(user_data);
  if (e->first.empty()) {
    char buf[512];
    std::vsnprintf(buf, sizeof(buf), format, args);
    e->first = std::string(module ? module : "") + ": " + buf;
  }
  return 1;
}
int OnWarning(TIFF*, void*, const char*, const char*, va_list) { return 1; }

struct Closer {
  void operator()(TIFF* t) const {
    if (t) TIFFClose(t);
  }
};

void ReadDescription(const std::string& text, HeightMap& map) {
  const nlohmann::json d = nlohmann::json::parse(text, nullptr, false);
  if (d.is_discarded() || !d.is_object() || !d.contains("semvis")) return;
  const nlohmann::json& s = d["semvis"];
  if (!s.is_object() || !s.contains("height_map") || !s["height_map"].is_object()) return;
  const nlohmann::json& h = s["height_map"];
  auto number = [&](const char* key, double& out) {
    if (h.contains(key) && h[key].is_number()) out = h[key].get<double>();
  };
  number("pixel_size_m", map.pixel_size_m);
  number("x_min_m", map.x_min_m);
  number("y_max_m", map.y_max_m);
  if (h.contains("plane_from_world") && h["plane_from_world"].is_array() &&
      h["plane_from_world"].size() == 16) {
    Eigen::Matrix4d m;
    for (int k = 0; k < 16; ++k) {
      if (!h["plane_from_world"][k].is_number()) return;
      m(k / 4, k % 4) = h["plane_from_world"][k].get<double>();
    }
    map.plane_from_world.matrix() = m;
  }
}

// ---- PNG.

constexpr double kViridis[5][3] = {{68, 1, 84}, {59, 82, 139}, {33, 145, 140}, {94, 201, 98}, {253, 231, 37}};

cv::Vec3b ColourOf(double t) {
  t = std::clamp(t, 0.0, 1.0) * 4;
  const int k = std::min(3, static_cast<int>(t));
  const double f = t - k;
  cv::Vec3b bgr;
  for (int c = 0; c < 3; ++c) {
    bgr[2 - c] = static_cast<std::uint8_t>(std::lround(kViridis[k][c] * (1 - f) + kViridis[k + 1][c] * f));
  }
  return bgr;
}

double Quantile(std::vector<float> v, double q) {
  const std::size_t k = static_cast<std::size_t>(std::clamp(q, 0.0, 1.0) * (v.size() - 1));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// A length as "2 um", "500 nm" or "1.5 mm".
std::string LengthLabel(double m) {
  const double a = std::abs(m);
  char buf[32];
  if (a >= 1e-3) {
    std::snprintf(buf, sizeof(buf), "%.3g mm", m * 1e3);
  } else if (a >= 1e-6 || a == 0) {
    std::snprintf(buf, sizeof(buf), "%.3g um", m * 1e6);
  } else {
    std::snprintf(buf, sizeof(buf), "%.3g nm", m * 1e9);
  }
  return buf;
}

// 1, 2 or 5 x 10^k, the largest not above `limit`.
double NiceLength(double limit) {
  const double decade = std::pow(10.0, std::floor(std::log10(limit)));
  for (double f : {5.0, 2.0, 1.0}) {
    if (f * decade <= limit) return f * decade;
  }
  return decade;
}

void Text(cv::Mat& canvas, const std::string& s, cv::Point at) {
  cv::putText(canvas, s, at, cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
}

}  // namespace

void WriteHeightTiff(const std::filesystem::path& path, const HeightMap& map) {
  SEMVIS_CHECK(!map.height_m.empty(), path.string() << ": empty height map");
  SEMVIS_CHECK(std::isfinite(map.pixel_size_m) && map.pixel_size_m > 0,
               path.string() << ": pixel size must be > 0, got " << map.pixel_size_m);
  WriteFileAtomic(path, EncodeFloatTiff(map));
}

HeightMap ReadHeightTiff(const std::filesystem::path& path) {
  std::error_code ec;
  SEMVIS_CHECK_IO(std::filesystem::is_regular_file(path, ec), path.string() << ": no such file");
  TiffError error;
  TIFFOpenOptions* options = TIFFOpenOptionsAlloc();
  TIFFOpenOptionsSetErrorHandlerExtR(options, OnError, &error);
  TIFFOpenOptionsSetWarningHandlerExtR(options, OnWarning, nullptr);
  TIFFOpenOptionsSetMaxSingleMemAlloc(options, tmsize_t{1} << 31);
  std::unique_ptr<TIFF, Closer> tif(TIFFOpenExt(path.string().c_str(), "r", options));
  TIFFOpenOptionsFree(options);
  SEMVIS_CHECK_IO(tif != nullptr, path.string() << ": not a TIFF (" << error.first << ")");
  TIFF* t = tif.get();
  std::uint32_t w = 0, h = 0;
  std::uint16_t bits = 0, samples = 1, format = SAMPLEFORMAT_UINT, planar = PLANARCONFIG_CONTIG;
  TIFFGetField(t, TIFFTAG_IMAGEWIDTH, &w);
  TIFFGetField(t, TIFFTAG_IMAGELENGTH, &h);
  TIFFGetFieldDefaulted(t, TIFFTAG_BITSPERSAMPLE, &bits);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLESPERPIXEL, &samples);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLEFORMAT, &format);
  TIFFGetFieldDefaulted(t, TIFFTAG_PLANARCONFIG, &planar);
  SEMVIS_CHECK_IO(bits == 32 && samples == 1 && format == SAMPLEFORMAT_IEEEFP,
                  path.string() << ": not a height map (need one 32-bit float sample a pixel, got "
                                << samples << " x " << bits << "-bit"
                                << (format == SAMPLEFORMAT_IEEEFP ? " float" : " integer") << ")");
  SEMVIS_CHECK_IO(!TIFFIsTiled(t), path.string() << ": tiled TIFFs are not supported");
  SEMVIS_CHECK_IO(w > 0 && h > 0 && w <= 65536 && h <= 65536 && std::uint64_t{w} * h <= (1ull << 28),
                  path.string() << ": image size " << w << " x " << h << " is out of range");
  HeightMap map;
  char* description = nullptr;
  if (TIFFGetField(t, TIFFTAG_IMAGEDESCRIPTION, &description) == 1 && description) {
    ReadDescription(description, map);
  }
  if (!(map.pixel_size_m > 0)) {
    float xres = 0;
    std::uint16_t unit = RESUNIT_INCH;
    TIFFGetFieldDefaulted(t, TIFFTAG_RESOLUTIONUNIT, &unit);
    if (TIFFGetField(t, TIFFTAG_XRESOLUTION, &xres) == 1 && xres > 0 &&
        (unit == RESUNIT_CENTIMETER || unit == RESUNIT_INCH)) {
      map.pixel_size_m = (unit == RESUNIT_CENTIMETER ? 0.01 : 0.0254) / xres;
    }
  }
  SEMVIS_CHECK_IO(std::isfinite(map.pixel_size_m) && map.pixel_size_m > 0,
                  path.string() << ": no pixel size in the metadata (semvis description or "
                                   "XResolution in cm or inch)");
  map.height_m.Resize(static_cast<int>(w), static_cast<int>(h));
  SEMVIS_CHECK_IO(TIFFScanlineSize(t) == static_cast<tmsize_t>(4) * w,
                  path.string() << ": unexpected scanline size");
  for (std::uint32_t v = 0; v < h; ++v) {
    SEMVIS_CHECK_IO(TIFFReadScanline(t, map.height_m.row(static_cast<int>(v)), v, 0) == 1,
                    path.string() << ": truncated or corrupt at row " << v << " (" << error.first << ")");
  }
  return map;
}

void WriteHeightPng(const std::filesystem::path& path, const HeightMap& map, const HeightPngOptions& options) {
  const ImageF32& h = map.height_m;
  SEMVIS_CHECK(!h.empty(), path.string() << ": empty height map");
  std::vector<float> valid;
  for (std::size_t k = 0; k < h.size(); ++k) {
    if (std::isfinite(h.data()[k])) valid.push_back(h.data()[k]);
  }
  double lo = options.min_m, hi = options.max_m;
  if (std::isnan(lo) || std::isnan(hi)) {
    lo = valid.empty() ? 0.0 : Quantile(valid, 0.01);
    hi = valid.empty() ? 1.0 : Quantile(valid, 0.99);
  }
  if (!(hi > lo)) hi = lo + std::max(1e-12, std::abs(lo) * 1e-6);
  const int zoom = std::max(1, (options.min_side_px + std::max(h.width(), h.height()) - 1) /
                                   std::max(h.width(), h.height()));
  const int mw = h.width() * zoom, mh = h.height() * zoom;
  const int margin = 12, bar_w = 18, label_w = 90, bottom = 44;
  cv::Mat canvas(mh + 2 * margin + bottom, mw + 3 * margin + bar_w + label_w, CV_8UC3, cv::Scalar(255, 255, 255));
  for (int y = 0; y < mh; ++y) {
    for (int x = 0; x < mw; ++x) {
      const float z = h(x / zoom, y / zoom);
      canvas.at<cv::Vec3b>(margin + y, margin + x) =
          std::isfinite(z) ? ColourOf((z - lo) / (hi - lo)) : cv::Vec3b(160, 160, 160);
    }
  }
  // Colour bar, top = hi.
  const int bx = 2 * margin + mw;
  for (int y = 0; y < mh; ++y) {
    const cv::Vec3b c = ColourOf(1.0 - double(y) / std::max(1, mh - 1));
    for (int x = 0; x < bar_w; ++x) canvas.at<cv::Vec3b>(margin + y, bx + x) = c;
  }
  cv::rectangle(canvas, cv::Rect(bx, margin, bar_w, mh), cv::Scalar(0, 0, 0));
  for (int k = 0; k <= 4; ++k) {
    const int y = margin + static_cast<int>(std::lround((mh - 1) * k / 4.0));
    cv::line(canvas, {bx + bar_w, y}, {bx + bar_w + 4, y}, cv::Scalar(0, 0, 0));
    Text(canvas, LengthLabel(hi - (hi - lo) * k / 4.0), {bx + bar_w + 7, y + 5});
  }
  // Scale bar: a nice length up to a quarter of the map width.
  const double bar_m = NiceLength(0.25 * h.width() * map.pixel_size_m);
  const int bar_px = std::max(1, static_cast<int>(std::lround(bar_m / map.pixel_size_m * zoom)));
  const int sy = margin + mh + 14;
  cv::rectangle(canvas, cv::Rect(margin, sy, bar_px, 6), cv::Scalar(0, 0, 0), cv::FILLED);
  Text(canvas, LengthLabel(bar_m), {margin, sy + 24});
  Text(canvas, "height", {bx, sy + 24});
  ImageRgb8 rgb(canvas.cols, canvas.rows);
  for (int y = 0; y < canvas.rows; ++y) {
    for (int x = 0; x < canvas.cols; ++x) {
      const cv::Vec3b c = canvas.at<cv::Vec3b>(y, x);
      rgb(x, y) = Rgb8{c[2], c[1], c[0]};
    }
  }
  WriteImage(path, rgb);
}

void WriteProfileCsv(const std::filesystem::path& path, const std::vector<ProfileSample>& profile) {
  std::ostringstream s;
  s.precision(10);
  s << "distance_m,u_px,v_px,height_m\n";
  for (const ProfileSample& p : profile) {
    s << p.distance_m << "," << p.u << "," << p.v << ",";
    if (std::isfinite(p.height_m)) {
      s << p.height_m;
    } else {
      s << "nan";
    }
    s << "\n";
  }
  WriteFileAtomic(path, s.str());
}

}  // namespace semvis
