// Void fields with OpenVDB: see voids.hpp.
#include <frmdem/io/voids.hpp>

#include <openvdb/io/File.h>
#include <openvdb/tools/FastSweeping.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/ParticlesToLevelSet.h>
#include <openvdb/tree/LeafManager.h>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <atomic>
#include <limits>
#include <mutex>
#include <stdexcept>

namespace frmdem::voids {

namespace {

// ParticlesToLevelSet's particle list over frmdem's structure-of-arrays
// positions and radii (no copy).
struct ParticleList {
  using PosType = openvdb::Vec3R;
  std::span<const Vec3> pos;
  std::span<const double> radius;
  std::size_t size() const { return pos.size(); }
  void getPos(std::size_t n, openvdb::Vec3R& x) const { x = openvdb::Vec3R(pos[n].x(), pos[n].y(), pos[n].z()); }
  void getPosRad(std::size_t n, openvdb::Vec3R& x, openvdb::Real& r) const {
    getPos(n, x);
    r = radius[n];
  }
};

openvdb::math::Transform::Ptr lattice(double h, const Vec3& origin) {
  auto xf = openvdb::math::Transform::createLinearTransform(h);
  xf->postTranslate(openvdb::Vec3d(origin.x() + h / 2, origin.y() + h / 2, origin.z() + h / 2));
  return xf;
}

// Signed distance to the union of the spheres, exact (min over spheres of
// |x - c| - r) within `width` voxels of every surface, -width h / +width h beyond.
openvdb::FloatGrid::Ptr rasterize(const ParticleList& pl, const openvdb::math::Transform::Ptr& xf, double h,
                                  double width) {
  auto g = openvdb::FloatGrid::create(static_cast<float>(width * h));
  g->setTransform(xf);
  g->setGridClass(openvdb::GRID_LEVEL_SET);
  openvdb::tools::ParticlesToLevelSet<openvdb::FloatGrid> raster(*g);
  // Its defaults drop spheres under 1.5 or over 100 voxels in radius, which
  // would turn fine fragments (or coarse voxels) into void.
  raster.setRmin(0);
  raster.setRmax(std::numeric_limits<double>::max());
  raster.rasterizeSpheres(pl);
  raster.finalize(/*prune=*/true);
  return g;
}

double quantile(const std::vector<float>& sorted, double q) {
  if (sorted.empty()) return 0;
  const double x = q * double(sorted.size() - 1);
  const auto k = static_cast<std::size_t>(x);
  if (k + 1 >= sorted.size()) return sorted.back();
  return sorted[k] + (x - double(k)) * (sorted[k + 1] - sorted[k]);
}

}  // namespace

void initialize() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

Plan plan(std::span<const Vec3> pos, std::span<const double> radius, const Region& region, const Options& o) {
  if (pos.size() != radius.size()) throw std::invalid_argument("voids: positions and radii differ in length");
  double rmin = std::numeric_limits<double>::infinity(), rmax = 0;
  for (double r : radius) {
    rmin = std::min(rmin, r);
    rmax = std::max(rmax, r);
  }
  Plan p;
  if (o.voxel > 0) p.voxel = o.voxel;
  else if (!radius.empty() && rmin > 0) p.voxel = 2 * rmin / 5;
  else throw std::invalid_argument("voids: no particles to take the default voxel size (d_min / 5) from");
  p.cell = o.cell > 0 ? o.cell : 4 * rmax;
  if (!(p.cell > 0)) p.cell = p.voxel;
  Vec3 lo = Vec3::Zero(), hi = Vec3::Zero();
  switch (region.shape) {
    case Region::Shape::Auto: {
      if (pos.empty()) throw std::invalid_argument("voids: no particles to take the region from");
      lo = Vec3::Constant(std::numeric_limits<double>::infinity());
      hi = -lo;
      for (std::size_t i = 0; i < pos.size(); ++i) {
        lo = lo.cwiseMin(pos[i] - Vec3::Constant(radius[i]));
        hi = hi.cwiseMax(pos[i] + Vec3::Constant(radius[i]));
      }
      // One largest radius in from every face: the gaps against flat walls are not pore space.
      lo.array() += rmax;
      hi.array() -= rmax;
      break;
    }
    case Region::Shape::Box:
      lo = region.lo;
      hi = region.hi;
      break;
    case Region::Shape::Cylinder:
      if (!(region.radius > 0)) throw std::invalid_argument("voids: a cylinder region needs radius > 0");
      lo = Vec3(region.center.x() - region.radius, region.center.y() - region.radius, region.z_min);
      hi = Vec3(region.center.x() + region.radius, region.center.y() + region.radius, region.z_max);
      break;
  }
  if (!((hi - lo).array() > 0).all())
    throw std::invalid_argument(fmt::format("voids: the region [{}, {}, {}] .. [{}, {}, {}] is empty", lo.x(), lo.y(),
                                            lo.z(), hi.x(), hi.y(), hi.z()));
  p.origin = lo;
  // Voxels whose centre lies in [lo, hi]: a box whose sides are whole voxels is tiled exactly.
  for (int a = 0; a < 3; ++a)
    p.dims[a] = std::max<std::int64_t>(1, std::llround((hi[a] - lo[a]) / p.voxel));
  return p;
}

namespace {

// The distribution of the distance from the void voxels to the solid.
void distance_stats(const openvdb::FloatGrid& pore_distance, const Options& o, Stats& s) {
  std::vector<float> d;
  d.reserve(s.void_voxels);
  for (auto it = pore_distance.tree().cbeginValueOn(); it; ++it) d.push_back(*it);
  std::sort(d.begin(), d.end());
  double sum = 0;
  for (float x : d) sum += x;
  s.distance_mean = d.empty() ? 0 : sum / double(d.size());
  s.distance_median = quantile(d, 0.5);
  s.distance_p10 = quantile(d, 0.1);
  s.distance_p25 = quantile(d, 0.25);
  s.distance_p75 = quantile(d, 0.75);
  s.distance_p90 = quantile(d, 0.9);
  s.distance_max = d.empty() ? 0 : d.back();
  const int bins = std::max(1, o.bins);
  s.histogram.assign(bins, 0);
  s.histogram_edges.resize(bins + 1);
  for (int b = 0; b <= bins; ++b) s.histogram_edges[b] = s.distance_max * b / bins;
  for (float x : d) {
    const int b = s.distance_max > 0 ? static_cast<int>(x / s.distance_max * bins) : 0;
    ++s.histogram[std::clamp(b, 0, bins - 1)];
  }
}

// Connected void: OpenVDB's face-connected segmentation of the void mask.
void void_components(const openvdb::BoolGrid& void_mask, const Options& o, double v3, Stats& s) {
  std::vector<openvdb::BoolGrid::Ptr> parts;
  if (s.void_voxels > 0) openvdb::tools::extractActiveVoxelSegmentMasks(void_mask, parts);
  if (parts.empty()) return;
  std::uint64_t largest = 0;
  for (const auto& g : parts) {
    const std::uint64_t n = g->activeVoxelCount();
    largest = std::max<std::uint64_t>(largest, n);
    (n >= o.min_component_voxels ? s.components : s.specks) += 1;
  }
  s.largest_component_volume = double(largest) * v3;
  s.largest_component_fraction = double(largest) / double(s.void_voxels);
}

// Porosity on cells of edge `cell` from the region's lower corner: void
// over region voxels of each cell (cells cut by the region count only
// their part inside it).
openvdb::FloatGrid::Ptr porosity_field(const openvdb::BoolGrid& region_mask, const openvdb::BoolGrid& void_mask,
                                       const Plan& pl) {
  using openvdb::Coord;
  const double h = pl.voxel, c = pl.cell;
  std::vector<int> cell_of[3];
  for (int a = 0; a < 3; ++a) {
    cell_of[a].resize(pl.dims[a]);
    for (std::int64_t i = 0; i < pl.dims[a]; ++i) cell_of[a][i] = static_cast<int>(std::floor((i + 0.5) * h / c));
  }
  auto count_region = openvdb::Int32Grid::create(0), count_void = openvdb::Int32Grid::create(0);
  {
    auto ar = count_region->getAccessor();
    auto av = count_void->getAccessor();
    auto vm = void_mask.getConstAccessor();
    for (auto it = region_mask.tree().cbeginValueOn(); it; ++it) {
      const Coord q = it.getCoord();
      const Coord cc(cell_of[0][q.x()], cell_of[1][q.y()], cell_of[2][q.z()]);
      ar.setValue(cc, ar.getValue(cc) + 1);
      if (vm.isValueOn(q)) av.setValue(cc, av.getValue(cc) + 1);
    }
  }
  auto porosity = openvdb::FloatGrid::create(0.f);
  porosity->setTransform(lattice(c, pl.origin));
  porosity->setName("porosity");
  porosity->setGridClass(openvdb::GRID_FOG_VOLUME);
  auto ap = porosity->getAccessor();
  auto av = count_void->getConstAccessor();
  for (auto it = count_region->tree().cbeginValueOn(); it; ++it)
    ap.setValue(it.getCoord(), float(av.getValue(it.getCoord())) / float(*it));
  return porosity;
}

}  // namespace

Fields compute(std::span<const Vec3> pos, std::span<const double> radius, const Region& region, const Options& o) {
  initialize();
  using openvdb::Coord;
  using openvdb::CoordBBox;
  const Plan pl = plan(pos, radius, region, o);
  const double h = pl.voxel;
  const auto xf = lattice(h, pl.origin);
  const ParticleList particles{pos, radius};
  double rmax = 0;
  for (double r : radius) rmax = std::max(rmax, r);

  Fields f;
  f.level_set = rasterize(particles, xf, h, o.half_width);
  f.level_set->setName("level_set");

  // The region as a voxel mask on the same lattice.
  auto region_mask = openvdb::BoolGrid::create(false);
  region_mask->setTransform(xf);
  region_mask->denseFill(CoordBBox(Coord(0, 0, 0), Coord(int(pl.dims[0] - 1), int(pl.dims[1] - 1), int(pl.dims[2] - 1))),
                         true, true);
  if (region.shape == Region::Shape::Cylinder) {
    openvdb::tree::LeafManager<openvdb::BoolTree> leaves(region_mask->tree());
    const double cx = region.center.x(), cy = region.center.y(), r2 = region.radius * region.radius;
    leaves.foreach([&](openvdb::BoolTree::LeafNodeType& leaf, std::size_t) {
      for (auto it = leaf.beginValueOn(); it; ++it) {
        const openvdb::Vec3d w = xf->indexToWorld(it.getCoord());
        if ((w.x() - cx) * (w.x() - cx) + (w.y() - cy) * (w.y() - cy) > r2) it.setValueOff();
      }
    });
  }

  // Distance from the pore voxels to the solid. Outside the spheres the
  // distance to their union is exactly min over spheres of |x - c| - r, which
  // ParticlesToLevelSet computes within its band: a band of one largest
  // radius covers the pores of a packing. Void voxels beyond it (a loose
  // packing, an empty corner) get the distance by fast sweeping from the
  // band's exact values (first order, only where needed).
  const double width = std::max(o.half_width, std::ceil(rmax / h) + 2);
  openvdb::FloatGrid::Ptr sdf = width <= o.half_width ? f.level_set : rasterize(particles, xf, h, width);
  auto void_mask = openvdb::BoolGrid::create(false);
  void_mask->setTransform(xf);
  void_mask->setTree(std::make_shared<openvdb::BoolTree>(region_mask->tree()));
  std::atomic<std::uint64_t> beyond{0};
  {
    const float band = static_cast<float>(sdf->background());
    openvdb::tree::LeafManager<openvdb::BoolTree> leaves(void_mask->tree());
    leaves.foreach([&](openvdb::BoolTree::LeafNodeType& leaf, std::size_t) {
      auto acc = sdf->getConstUnsafeAccessor();
      std::uint64_t n = 0;
      for (auto it = leaf.beginValueOn(); it; ++it) {
        const float v = acc.getValue(it.getCoord());
        if (v <= 0) it.setValueOff();
        else n += v >= band;
      }
      beyond += n;
    });
  }
  if (beyond > 0) sdf = openvdb::tools::maskSdf(*sdf, *void_mask, /*ignoreActiveTiles=*/false, /*nIter=*/1);

  // The distance-in-pore grid: the void voxels, valued from the wide SDF.
  f.pore_distance = openvdb::FloatGrid::create(0.f);
  f.pore_distance->setTransform(xf);
  f.pore_distance->setName("pore_distance");
  f.pore_distance->setGridClass(openvdb::GRID_FOG_VOLUME);
  f.pore_distance->setTree(std::make_shared<openvdb::FloatTree>(void_mask->tree(), 0.f, openvdb::TopologyCopy()));
  {
    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(f.pore_distance->tree());
    leaves.foreach([&](openvdb::FloatTree::LeafNodeType& leaf, std::size_t) {
      auto acc = sdf->getConstUnsafeAccessor();
      for (auto it = leaf.beginValueOn(); it; ++it) it.setValue(acc.getValue(it.getCoord()));
    });
  }
  sdf.reset();

  Stats& s = f.stats;
  s.voxel = h;
  s.cell = pl.cell;
  const double v3 = h * h * h;
  s.region_voxels = region_mask->activeVoxelCount();
  s.void_voxels = void_mask->activeVoxelCount();
  s.solid_voxels = s.region_voxels - s.void_voxels;
  s.region_volume = double(s.region_voxels) * v3;
  s.solid_volume = double(s.solid_voxels) * v3;
  s.void_volume = double(s.void_voxels) * v3;
  s.extended_voxels = beyond;
  s.porosity = s.region_voxels ? double(s.void_voxels) / double(s.region_voxels) : 0.0;

  distance_stats(*f.pore_distance, o, s);
  void_components(*void_mask, o, v3, s);
  f.porosity = porosity_field(*region_mask, *void_mask, pl);
  return f;
}

void write_vdb(const std::filesystem::path& file, const Fields& fields, double time) {
  initialize();
  openvdb::GridPtrVec grids{fields.level_set, fields.porosity, fields.pore_distance};
  openvdb::MetaMap meta;
  meta.insertMeta("time", openvdb::DoubleMetadata(time));
  meta.insertMeta("voxel_size", openvdb::DoubleMetadata(fields.stats.voxel));
  meta.insertMeta("porosity", openvdb::DoubleMetadata(fields.stats.porosity));
  meta.insertMeta("creator", openvdb::StringMetadata("frmdem"));
  const std::filesystem::path tmp = file.string() + ".tmp";
  {
    openvdb::io::File out(tmp.string());
    out.write(grids, meta);
    out.close();
  }
  std::filesystem::rename(tmp, file);  // a reader never sees half a file
}

}  // namespace frmdem::voids
