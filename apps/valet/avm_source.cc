#include "avm_source.h"

#include <fmt/format.h>

#include <vector>

#include "valet/common/error.h"

namespace valet::cli {

cv::Mat AvmSource::render(const std::map<std::string, cv::Mat>& images, int frame_index) const {
  std::vector<cv::Mat> src;
  for (const auto& s : lut.header().sources) {
    auto it = images.find(s.name);
    if (it == images.end()) {
      throw InputError(fmt::format("frame {}: camera '{}' missing", frame_index, s.name));
    }
    src.push_back(it->second);
  }
  return lut.apply(src);
}

AvmSource make_avm(const camera::Rig& rig, double extent_scale) {
  surround::AvmGeometry g = surround::default_avm_geometry(rig);
  g.extent_width *= extent_scale;
  g.extent_height *= extent_scale;
  g.ppm /= extent_scale;
  return make_avm(rig, g);
}

AvmSource make_avm(const camera::Rig& rig, const surround::AvmGeometry& geometry) {
  AvmSource a;
  surround::AvmOptions opt;
  opt.geometry = geometry;
  a.geometry = opt.geometry;
  a.lut = surround::build_avm_lut(rig, opt);
  a.frame.width = a.geometry.width();
  a.frame.height = a.geometry.height();
  a.frame.px_per_m = a.geometry.ppm;
  a.frame.center = a.geometry.center;
  return a;
}

}  // namespace valet::cli
