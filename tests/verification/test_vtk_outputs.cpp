// Force chains and the coarse-grained section: written by VTK, read back with
// VTK's readers, checked against hand calculation (Hertz forces of known
// overlaps, exact coarse-graining of rigid and linear fields), and one tiny
// run through the driver with the outputs on.
#include "frmdem_test/support.hpp"

#include <frmdem/measure/fields.hpp>
#include <frmdem/io/vtk.hpp>
#include <frmdem/run/run.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include <vtkCellArray.h>
#include <vtkCellData.h>
#include <vtkDataArray.h>
#include <vtkFieldData.h>
#include <vtkIdList.h>
#include <vtkImageData.h>
#include <vtkPointData.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>
#include <vtkXMLDataElement.h>
#include <vtkXMLImageDataReader.h>
#include <vtkXMLPolyDataReader.h>
#include <vtkXMLUtilities.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <regex>
#include <string>
#include <tuple>
#include <vector>

using namespace frmdem;
namespace fs = std::filesystem;

namespace {

using test::sphere;

fs::path scratch(const std::string& tag) {
  const fs::path d = fs::temp_directory_path() / ("frmdem_vtk_" + tag + "_" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

vtkSmartPointer<vtkPolyData> read_vtp(const fs::path& p) {
  auto r = vtkSmartPointer<vtkXMLPolyDataReader>::New();
  r->SetFileName(p.c_str());
  r->Update();
  EXPECT_EQ(r->GetErrorCode(), 0u) << p;
  return r->GetOutput();
}

vtkSmartPointer<vtkImageData> read_vti(const fs::path& p) {
  auto r = vtkSmartPointer<vtkXMLImageDataReader>::New();
  r->SetFileName(p.c_str());
  r->Update();
  EXPECT_EQ(r->GetErrorCode(), 0u) << p;
  return r->GetOutput();
}

// The file attributes of a .pvd's DataSets, in order.
std::vector<std::string> pvd_files(const fs::path& p) {
  vtkSmartPointer<vtkXMLDataElement> root;
  root.TakeReference(vtkXMLUtilities::ReadElementFromFile(p.c_str()));
  std::vector<std::string> out;
  if (!root) return out;
  vtkXMLDataElement* c = root->FindNestedElementWithName("Collection");
  for (int k = 0; c && k < c->GetNumberOfNestedElements(); ++k) out.push_back(c->GetNestedElement(k)->GetAttribute("file"));
  return out;
}

double hertz(const Material& m, double r_star, double delta) {
  return 4.0 / 3.0 * m.e_star() * std::sqrt(r_star) * std::pow(delta, 1.5);
}

// Two 1 mm spheres and a 0.5 mm one with known overlaps, both big ones on a
// floor platen, one sphere touching nothing. The small one slides past A.
struct Scene {
  static constexpr double R = 1e-3, r = 0.5e-3;
  static constexpr double d_ab = 10e-6, d_ac = 5e-6, d_wall = 20e-6, v_slide = 1e-3;
  Material mat;
  std::unique_ptr<Simulation> sim;
  Vec3 xa, xb, xc;
  Scene() {
    KernelSettings k;
    k.gravity = Vec3::Zero();
    mat = k.material;
    sim = std::make_unique<Simulation>(k);
    sim->add_boundary("floor", test::make_boundary("platen", "{point: [0, 0, 0], normal: [0, 0, 1]}"));
    xa = Vec3(0, 0, R - d_wall);
    xb = xa + Vec3(2 * R - d_ab, 0, 0);
    xc = xa + Vec3(0, R + r - d_ac, 0);
    sim->add_particle(sphere(xa, R));
    sim->add_particle(sphere(xb, R));
    sim->add_particle(sphere(xc, r, Vec3(0, 0, v_slide)));  // tangential to the A-C normal (y)
    sim->add_particle(sphere(Vec3(0.01, 0.01, 0.005), R));
    sim->init();  // one force pass
  }
};

}  // namespace

TEST(VtkForceChains, LinesCarryTheHertzForcesOfKnownOverlaps) {
  Scene s;
  const Simulation& sim = *s.sim;
  ASSERT_EQ(sim.pair_contacts(), 2u);
  ASSERT_EQ(sim.wall_contact_count(), 2u);
  ForceChains fc;
  gather_force_chains(sim, fc);
  const fs::path dir = scratch("chains");
  io::write_force_chains_vtp(dir / "fc.vtp", fc);
  auto pd = read_vtp(dir / "fc.vtp");
  ASSERT_EQ(pd->GetNumberOfLines(), 4) << "2 touching pairs + 2 wall contacts";
  ASSERT_EQ(pd->GetNumberOfCells(), 4);

  // By hand.
  const double f_ab = hertz(s.mat, Scene::R / 2, Scene::d_ab);
  const double f_ac = hertz(s.mat, Scene::R * Scene::r / (Scene::R + Scene::r), Scene::d_ac);
  const double f_w = hertz(s.mat, Scene::R, Scene::d_wall);
  const double mean = 0.5 * (f_ab + f_ac);
  // Sliding at v for one step from zero history: |F_t| = (S_t dt + c_t) v, c_t = c_n sqrt(S_t / S_n).
  const ContactConstants c = ContactConstants::from(s.mat, s.mat.friction);
  const double r_ac = Scene::R * Scene::r / (Scene::R + Scene::r);
  const double a = std::sqrt(r_ac * Scene::d_ac);
  const double m_a = 2790 * 4.0 / 3.0 * M_PI * std::pow(Scene::R, 3), m_c = 2790 * 4.0 / 3.0 * M_PI * std::pow(Scene::r, 3);
  const double m_star = m_a * m_c / (m_a + m_c);
  const double cn = c.eta * std::sqrt(2.0 / 3.0 * m_star * 2 * c.e_star * a);
  const double ft_ac = (8 * c.g_star * a * sim.dt() + cn * c.t_over_n) * Scene::v_slide;
  ASSERT_LT(ft_ac, c.friction * f_ac) << "the test needs the spring below the Coulomb limit";

  vtkDataArray* fn = pd->GetCellData()->GetArray("normal_force");
  vtkDataArray* ft = pd->GetCellData()->GetArray("tangential_force");
  vtkDataArray* strong = pd->GetCellData()->GetArray("strong");
  vtkDataArray* kind = pd->GetCellData()->GetArray("kind");
  ASSERT_TRUE(fn && ft && strong && kind);
  vtkDataArray* mean_read = pd->GetFieldData()->GetArray("mean_pair_normal_force");
  ASSERT_TRUE(mean_read);
  EXPECT_NEAR(mean_read->GetTuple1(0) / mean, 1.0, 1e-12);

  int seen_ab = 0, seen_ac = 0, seen_wall = 0;
  double got_ab = 0, got_ac = 0, got_ft = 0, got_w = 0;
  auto ids = vtkSmartPointer<vtkIdList>::New();
  for (vtkIdType cell = 0; cell < 4; ++cell) {
    pd->GetCellPoints(cell, ids);
    ASSERT_EQ(ids->GetNumberOfIds(), 2);
    Vec3 p0, p1;
    pd->GetPoint(ids->GetId(0), p0.data());
    pd->GetPoint(ids->GetId(1), p1.data());
    auto joins = [&](const Vec3& u, const Vec3& v) {
      return ((p0 - u).norm() < 1e-15 && (p1 - v).norm() < 1e-15) || ((p0 - v).norm() < 1e-15 && (p1 - u).norm() < 1e-15);
    };
    const double f = fn->GetTuple1(cell), t = ft->GetTuple1(cell);
    const int k = static_cast<int>(kind->GetTuple1(cell)), st = static_cast<int>(strong->GetTuple1(cell));
    if (joins(s.xa, s.xb)) {
      ++seen_ab;
      got_ab = f;
      EXPECT_EQ(k, 0);
      EXPECT_NEAR(f / f_ab, 1.0, 1e-12);
      EXPECT_EQ(t, 0.0);
      EXPECT_EQ(st, 1) << f << " N against the mean " << mean;
    } else if (joins(s.xa, s.xc)) {
      ++seen_ac;
      got_ac = f;
      got_ft = t;
      EXPECT_EQ(k, 0);
      EXPECT_NEAR(f / f_ac, 1.0, 1e-12);
      EXPECT_NEAR(t / ft_ac, 1.0, 1e-9);
      EXPECT_EQ(st, 0);
    } else {
      ++seen_wall;
      got_w = f;
      // From a big sphere's centre straight down to the floor surface z = 0.
      const Vec3& centre = (p0 - s.xa).norm() < 1e-15 || (p1 - s.xa).norm() < 1e-15 ? s.xa : s.xb;
      EXPECT_TRUE(joins(centre, Vec3(centre.x(), centre.y(), 0.0))) << "wall line " << cell;
      EXPECT_EQ(k, 1);
      EXPECT_NEAR(f / f_w, 1.0, 1e-12);
      EXPECT_EQ(t, 0.0);
      EXPECT_EQ(st, 1);
    }
  }
  EXPECT_EQ(seen_ab, 1);
  EXPECT_EQ(seen_ac, 1);
  EXPECT_EQ(seen_wall, 2);
  std::printf("[ measured ] F_AB %.9g N (hand %.9g), F_AC %.9g N (hand %.9g), F_wall %.9g N (hand %.9g), "
              "Ft_AC %.6g N (hand %.6g), mean pair Fn %.6g N\n",
              got_ab, f_ab, got_ac, f_ac, got_w, f_w, got_ft, ft_ac, mean_read->GetTuple1(0));
  fs::remove_all(dir);
}

TEST(VtkForceChains, SeriesListsEachFrameAndNoPairsMeansNothingStrong) {
  Scene s;
  const fs::path dir = scratch("series");
  fs::create_directories(dir / "vtk");
  io::PvdSeries pvd(dir / "force_chains.pvd");
  ForceChains fc;
  gather_force_chains(*s.sim, fc);
  io::write_force_chains_vtp(dir / "vtk" / "force_chains_000000.vtp", fc);
  pvd.add(0.0, dir / "vtk" / "force_chains_000000.vtp");
  // Lift the small sphere away: one pair left, its own force is the mean, so it is not strong.
  s.sim->particles.pos[2] += Vec3(0, 1e-3, 0);
  s.sim->particles_changed();
  s.sim->step();
  gather_force_chains(*s.sim, fc);
  EXPECT_EQ(fc.pairs, 1u);
  EXPECT_EQ(fc.walls, 2u);
  EXPECT_EQ(fc.strong[0], 0) << "a force equal to the mean is not above it";
  EXPECT_EQ(fc.mean_pair_normal_force, fc.normal_force[0]);
  io::write_force_chains_vtp(dir / "vtk" / "force_chains_000001.vtp", fc);
  pvd.add(s.sim->time(), dir / "vtk" / "force_chains_000001.vtp");
  const auto files = pvd_files(dir / "force_chains.pvd");
  ASSERT_EQ(files.size(), 2u);
  EXPECT_EQ(files[0], "vtk/force_chains_000000.vtp");
  EXPECT_EQ(files[1], "vtk/force_chains_000001.vtp");
  EXPECT_EQ(read_vtp(dir / files[0])->GetNumberOfLines(), 4);
  EXPECT_EQ(read_vtp(dir / files[1])->GetNumberOfLines(), 3);
  // Only walls: nothing is strong (there is no pair mean to compare with).
  Simulation lone(s.sim->settings());
  lone.add_boundary("floor", test::make_boundary("platen", "{point: [0, 0, 0], normal: [0, 0, 1]}"));
  lone.add_particle(sphere(Vec3(0, 0, 0.99e-3), 1e-3));
  lone.init();
  gather_force_chains(lone, fc);
  ASSERT_EQ(fc.size(), 1u);
  EXPECT_GT(fc.normal_force[0], 0.0);
  EXPECT_EQ(fc.strong[0], 0);
  fs::remove_all(dir);
}

namespace {

// A simple cubic lattice of spacing s in a cylinder about the z axis
// (rho <= 4.2 s, 0 <= z <= 10 s), one radius or random radii; with a cavity,
// no nodes at |x| <= s, 4 s <= z <= 6 s (the section's samples at its centre
// are 2 s from any particle).
Particles cubic_cylinder(double s, bool random_radii, bool cavity = false, std::uint32_t seed = 7) {
  Particles p;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> rr(0.2 * s, 0.5 * s);
  for (int k = 0; k <= 10; ++k)
    for (int j = -5; j <= 5; ++j)
      for (int i = -5; i <= 5; ++i) {
        if (std::hypot(i, j) > 4.2) continue;
        if (cavity && std::abs(i) <= 1 && k >= 4 && k <= 6) continue;
        p.add(sphere(Vec3(i * s, j * s, k * s), random_radii ? rr(rng) : 0.45 * s));
      }
  return p;
}

}  // namespace

TEST(VtkSection, RigidTranslationIsReturnedInEveryNonEmptyCell) {
  const double s = 1e-3;
  Particles p = cubic_cylinder(s, /*random_radii=*/true, /*cavity=*/true);
  const Vec3 T(1.3e-4, -2.1e-5, 7.7e-5), V(0.02, -0.01, 0.03);
  for (std::size_t q = 0; q < p.size(); ++q) {
    p.pos0[q] = p.pos[q];
    p.pos[q] += T;
    p.vel[q] = V;
  }
  SectionField f;
  coarse_grain_section(p, 0.0, 0.0, {0.5 * s, 1.5 * s}, f);
  const fs::path dir = scratch("rigid");
  io::write_section_vti(dir / "section.vti", f);
  auto img = read_vti(dir / "section.vti");
  int dims[3];
  img->GetDimensions(dims);
  EXPECT_EQ(dims[0], f.nx);
  EXPECT_EQ(dims[1], 1);
  EXPECT_EQ(dims[2], f.nz);
  // x from -4.2 s - r to 4.2 s + r (plus T) on multiples of h = s/2 about the axis.
  double org[3], sp[3];
  img->GetOrigin(org);
  img->GetSpacing(sp);
  EXPECT_NEAR(sp[0], 0.5 * s, 1e-18);
  EXPECT_NEAR(sp[2], 0.5 * s, 1e-18);
  EXPECT_NEAR(org[1], 0.0, 1e-18);
  vtkDataArray* u = img->GetPointData()->GetArray("displacement");
  vtkDataArray* um = img->GetPointData()->GetArray("displacement_magnitude");
  vtkDataArray* v = img->GetPointData()->GetArray("velocity");
  vtkDataArray* w = img->GetPointData()->GetArray("weight");
  vtkDataArray* cnt = img->GetPointData()->GetArray("count");
  ASSERT_TRUE(u && um && v && w && cnt);
  ASSERT_EQ(u->GetNumberOfTuples(), static_cast<vtkIdType>(f.nx) * f.nz);
  vtkIdType filled = 0, empty = 0;
  double worst_u = 0, worst_v = 0;
  for (vtkIdType c = 0; c < u->GetNumberOfTuples(); ++c) {
    if (cnt->GetTuple1(c) == 0) {
      ++empty;
      EXPECT_EQ(w->GetTuple1(c), 0.0);
      EXPECT_EQ(um->GetTuple1(c), 0.0);
      continue;
    }
    ++filled;
    EXPECT_GT(w->GetTuple1(c), 0.0);
    Vec3 uc, vc;
    u->GetTuple(c, uc.data());
    v->GetTuple(c, vc.data());
    worst_u = std::max(worst_u, (uc - T).norm() / T.norm());
    worst_v = std::max(worst_v, (vc - V).norm() / V.norm());
    EXPECT_NEAR(um->GetTuple1(c), T.norm(), 1e-12 * T.norm());
  }
  EXPECT_GT(filled, 100);
  EXPECT_GT(empty, 0) << "samples in the cavity";
  EXPECT_LT(worst_u, 1e-12);
  EXPECT_LT(worst_v, 1e-12);
  std::printf("[ measured ] rigid translation: %lld filled, %lld empty samples; worst relative error u %.3g, v %.3g\n",
              static_cast<long long>(filled), static_cast<long long>(empty), worst_u, worst_v);
  fs::remove_all(dir);
}

TEST(VtkSection, LinearFieldIsExactWhereTheLatticeIsSymmetricAndBoundedByGradTimesWidthElsewhere) {
  const double s = 1e-3, h = s, w = 1.5 * s;
  Particles p = cubic_cylinder(s, /*random_radii=*/false);
  // Eulerian fields u = (a z, 0, b z) and v = (0, 0, c x) at the particles' present positions.
  const double a = 0.01, b = -0.004, c = 2.0;
  for (std::size_t q = 0; q < p.size(); ++q) {
    const Vec3 x = p.pos[q];
    p.pos0[q] = x - Vec3(a * x.z(), 0, b * x.z());
    p.vel[q] = Vec3(0, 0, c * x.x());
  }
  SectionField f;
  coarse_grain_section(p, 0.0, 0.0, {h, w}, f);
  const fs::path dir = scratch("linear");
  io::write_section_vti(dir / "section.vti", f);
  auto img = read_vti(dir / "section.vti");
  vtkDataArray* u = img->GetPointData()->GetArray("displacement");
  vtkDataArray* v = img->GetPointData()->GetArray("velocity");
  vtkDataArray* cnt = img->GetPointData()->GetArray("count");
  vtkDataArray* wt = img->GetPointData()->GetArray("weight");
  ASSERT_TRUE(u && v && cnt && wt);
  const double m = p.mass[0];
  // By hand: a lattice node sees itself, 6 neighbours at s and 12 at sqrt2 s (sqrt3 s > w).
  const int expect_count = 19;
  const double expect_weight = m * (1 + 6 * (1 - s / w) + 12 * (1 - std::sqrt(2.0) * s / w));
  double worst_inner = 0, worst_edge = 0, bottom_edge = 0;
  int inner = 0, edge = 0;
  for (int k = 0; k < f.nz; ++k)
    for (int i = 0; i < f.nx; ++i) {
      const vtkIdType id = i + static_cast<vtkIdType>(f.nx) * k;
      if (cnt->GetTuple1(id) == 0) continue;
      double pt[3];
      img->GetPoint(id, pt);
      const Vec3 uc(u->GetComponent(id, 0), u->GetComponent(id, 1), u->GetComponent(id, 2));
      const Vec3 vc(v->GetComponent(id, 0), v->GetComponent(id, 1), v->GetComponent(id, 2));
      const double eu = (uc - Vec3(a * pt[2], 0, b * pt[2])).norm();
      const double ev = std::abs(vc.z() - c * pt[0]) + std::abs(vc.x()) + std::abs(vc.y());
      // Inner: the whole support (radius w < 2 s) is lattice: |x| <= 2 s, 2 s <= z <= 8 s.
      const long ix = std::lround(pt[0] / s), iz = std::lround(pt[2] / s);
      if (std::abs(ix) <= 2 && iz >= 2 && iz <= 8) {
        ++inner;
        EXPECT_EQ(cnt->GetTuple1(id), expect_count);
        EXPECT_NEAR(wt->GetTuple1(id) / expect_weight, 1.0, 1e-12);
        worst_inner = std::max({worst_inner, eu / (std::hypot(a, b) * 10 * s), ev / (c * 5 * s)});
      } else {
        ++edge;
        // Every contributor lies within w: the mean is off by at most |grad u| w.
        EXPECT_LE(eu, std::hypot(a, b) * w * (1 + 1e-12)) << "sample " << i << ", " << k;
        EXPECT_LE(ev, c * w * (1 + 1e-12)) << "sample " << i << ", " << k;
        worst_edge = std::max(worst_edge, eu / (std::hypot(a, b) * w));
        if (iz == 0 && ix == 0) bottom_edge = eu / (std::hypot(a, b) * w);
      }
    }
  EXPECT_EQ(inner, 5 * 7);
  EXPECT_GT(edge, 0);
  EXPECT_LT(worst_inner, 1e-12);
  // At the bottom row only particles above contribute: the bound is not idle.
  EXPECT_GT(bottom_edge, 0.05);
  std::printf("[ measured ] linear field: %d inner samples, worst error %.3g of the field range; %d edge samples, "
              "worst %.3f of |grad u| w (bottom centre %.3f)\n",
              inner, worst_inner, edge, worst_edge, bottom_edge);
  fs::remove_all(dir);
}

namespace {

const char* kTinyRun = R"(name: vtk_tiny
seed: 3
gravity: [0, 0, -2000]
particles:
  generate:
    count: 40
    grading: {sizes: [1 mm, 1.2 mm], passing: [0 %, 100 %]}
    region: {shape: cylinder, radius: 2.4 mm, z_min: 0.6 mm, z_max: 14 mm}
boundaries:
  - {name: floor, type: platen, point: [0, 0, 0], normal: [0, 0, 1]}
  - {name: wall, type: cylinder, radius: 2.5 mm, height: 14 mm}
protocol:
  - name: drop
    stop: {time: 8 ms}
    output: {every: 1 ms, vtk_every: 2 ms}
)";

std::string tiny_with_output(const std::string& output) { return std::string(kTinyRun) + output; }

int run_file(const fs::path& dir, const std::string& yaml) {
  std::ofstream(dir / "run.yaml") << yaml;
  RunSpec spec = load_run_spec(dir / "run.yaml", test::registry());
  RunOptions o;
  o.out_dir = dir / "out";
  o.quiet = true;
  o.threads = 1;
  return execute_run(spec, test::registry(), o);
}

}  // namespace

TEST(VtkRun, TinyRunWritesForceChainsAndSectionSeriesThatLoad) {
  const fs::path dir = scratch("run");
  ASSERT_EQ(run_file(dir, tiny_with_output("output: {force_chains: true, section: {spacing: 1 mm, width: 2 mm}}\n")), 0);
  const fs::path out = dir / "out";
  const auto parts = pvd_files(out / "particles.pvd");
  const auto chains = pvd_files(out / "force_chains.pvd");
  const auto sections = pvd_files(out / "section.pvd");
  ASSERT_EQ(parts.size(), 5u) << "frames at 0, 2, 4, 6 and 8 ms";
  ASSERT_EQ(chains.size(), parts.size());
  ASSERT_EQ(sections.size(), parts.size());
  for (std::size_t k = 0; k < parts.size(); ++k) {
    EXPECT_EQ(chains[k], fmt::format("vtk/force_chains_{:06d}.vtp", k));
    EXPECT_EQ(sections[k], fmt::format("vtk/section_{:06d}.vti", k));
    ASSERT_TRUE(fs::exists(out / chains[k]));
    ASSERT_TRUE(fs::exists(out / sections[k]));
  }
  // The last frame is the end state that summary.json counts.
  const auto summary = nlohmann::json::parse(std::ifstream(out / "summary.json"));
  auto pd = read_vtp(out / chains.back());
  const long long contacts = summary["contacts"], walls = summary["wall_contacts"];
  EXPECT_GT(walls, 0) << "the spheres have landed";
  EXPECT_GT(contacts, 10) << "and pile up in the cylinder";
  EXPECT_EQ(pd->GetNumberOfLines(), contacts + walls);
  vtkDataArray* kind = pd->GetCellData()->GetArray("kind");
  vtkDataArray* fn = pd->GetCellData()->GetArray("normal_force");
  ASSERT_TRUE(kind && fn);
  long long n_wall = 0;
  for (vtkIdType c = 0; c < pd->GetNumberOfCells(); ++c) {
    n_wall += kind->GetTuple1(c) == 1;
    EXPECT_GE(fn->GetTuple1(c), 0.0);
  }
  EXPECT_EQ(n_wall, walls);
  // The section's mean displacement is a convex combination of the particles' own.
  auto parts_last = read_vtp(out / parts.back());
  vtkDataArray* pu = parts_last->GetPointData()->GetArray("displacement");
  ASSERT_TRUE(pu);
  double lo = 1e300, hi = -1e300;
  for (vtkIdType q = 0; q < pu->GetNumberOfTuples(); ++q) {
    lo = std::min(lo, pu->GetComponent(q, 2));
    hi = std::max(hi, pu->GetComponent(q, 2));
  }
  EXPECT_LT(hi, -1e-4) << "everything fell";
  auto img = read_vti(out / sections.back());
  double sp[3];
  img->GetSpacing(sp);
  EXPECT_NEAR(sp[0], 1e-3, 1e-15);
  EXPECT_NEAR(img->GetFieldData()->GetArray("width")->GetTuple1(0), 2e-3, 1e-15);
  vtkDataArray* su = img->GetPointData()->GetArray("displacement");
  vtkDataArray* sc = img->GetPointData()->GetArray("count");
  ASSERT_TRUE(su && sc && img->GetPointData()->GetArray("velocity"));
  int filled = 0;
  for (vtkIdType c = 0; c < su->GetNumberOfTuples(); ++c) {
    if (sc->GetTuple1(c) == 0) continue;
    ++filled;
    EXPECT_GE(su->GetComponent(c, 2), lo * (1 + 1e-12));
    EXPECT_LE(su->GetComponent(c, 2), hi * (1 - 1e-12));
  }
  EXPECT_GT(filled, 0);
  std::printf("[ measured ] tiny run: %zu frames; last frame %lld lines (%lld pairs + %lld walls); section %d x %d, "
              "%d filled samples; particle dz in [%.4g, %.4g] m\n",
              parts.size(), static_cast<long long>(pd->GetNumberOfLines()), contacts, walls,
              img->GetDimensions()[0], img->GetDimensions()[2], filled, lo, hi);
  fs::remove_all(dir);
}

// tools/section_plot.py draws the section from particle frames alone (runs
// that did not ask for output.section); its coarse-graining must be frmdem's.
// Its --check recomputes every written .vti from the frame's particles.
// `tools/TOOL OPTION RUN` on dir/out: exit code and what it printed.
static std::pair<int, std::string> check_with_tool(const fs::path& dir, const char* tool,
                                                   const char* option = "--check") {
  const fs::path path = fs::path(FRMDEM_SOURCE_DIR) / "tools" / tool;
  const fs::path log = dir / "check.log";
  const std::string cmd = fmt::format("/usr/bin/python3 '{}' {} '{}' > '{}' 2>&1", path.string(), option,
                                      (dir / "out").string(), log.string());
  const int rc = std::system(cmd.c_str());
  std::ifstream in(log);
  return {rc, std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>())};
}

TEST(VtkRun, SectionPlotToolRecomputesTheSectionFromTheParticles) {
  const fs::path dir = scratch("section_tool");
  ASSERT_EQ(run_file(dir, tiny_with_output("output: {section: {spacing: 0.7 mm, width: 1.9 mm}}\n")), 0);
  const auto [rc, text] = check_with_tool(dir, "section_plot.py");
  EXPECT_EQ(rc, 0) << text;
  EXPECT_NE(text.find("checked 5 frames"), std::string::npos) << text;
  std::printf("[ measured ] section_plot.py --check: %s", text.substr(text.rfind("checked")).c_str());
  fs::remove_all(dir);
}

// tools/force_chain_plot.py (Fig. 17) counts contacts from the line cells;
// its --check holds them against the C++ counts in timeseries.csv and the
// strong flags against the frame's own mean.
TEST(VtkRun, ForceChainPlotToolAgreesWithTheTimeseries) {
  const fs::path dir = scratch("chain_tool");
  ASSERT_EQ(run_file(dir, tiny_with_output("output: {force_chains: true}\n")), 0);
  const auto [rc, text] = check_with_tool(dir, "force_chain_plot.py");
  EXPECT_EQ(rc, 0) << text;
  EXPECT_NE(text.find("checked 5 frames: 5 agree"), std::string::npos) << text;
  fs::remove_all(dir);
}

// tools/broken_by_size.py --loads reads each original's largest contact force
// from the force-chain frames and its F' = strength pi R^2 sin^2(theta_0); a
// breakable original at or above F' in a frame is one the criterion should
// have broken, and makes it exit 1. The campaign's tiny crushable run, with
// force chains; then the same frames with sin^2(theta_0) scaled to 0.95 of
// the largest F/F' found: every ratio scales by 1 / that, so the largest
// becomes 1 / 0.95 and the tool must fail.
TEST(VtkRun, BrokenBySizeLoadsStayUnderTheCriterionsLimit) {
  const fs::path dir = scratch("loads");
  std::ifstream in(fs::path(FRMDEM_SOURCE_DIR) / "tests/data/campaign/tiny_run.yaml");
  std::string yaml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string off = "output: {vtk: false,", on = "output: {force_chains: true,";
  ASSERT_NE(yaml.find(off), std::string::npos);
  yaml.replace(yaml.find(off), off.size(), on);
  ASSERT_EQ(run_file(dir, yaml), 0);
  const auto summary = nlohmann::json::parse(std::ifstream(dir / "out" / "summary.json"));
  EXPECT_GT(int(summary["breakage"]["events"]), 0) << "the run must break something for the check to mean much";
  auto [rc, text] = check_with_tool(dir, "broken_by_size.py", "--loads");
  EXPECT_EQ(rc, 0) << text;
  const auto count = [](const std::string& t, const std::string& what) {
    int n = 0;
    for (auto at = t.find(what); at != std::string::npos; at = t.find(what, at + 1)) ++n;
    return n;
  };
  const int frames = count(text, " touching: F ~ d^");
  EXPECT_GE(frames, 5) << text;
  EXPECT_EQ(count(text, ", 0 breakable at or above F'"), frames) << text;
  EXPECT_NE(text.find(fmt::format("{} frames checked, d_lim 1.6 mm", frames)), std::string::npos) << text;
  const auto largest = [](const std::string& t) {
    const std::string key = "frames checked, d_lim 1.6 mm, largest breakable F/F' ";
    const auto at = t.find(key);
    return at == std::string::npos ? -1.0 : std::stod(t.substr(at + key.size()));
  };
  const double top = largest(text);
  ASSERT_GT(top, 0.3) << text;
  ASSERT_LT(top, 1.0) << text;

  // --where: each split (four heights, three distances from the axis) holds
  // every original of the shear's start and every one that broke, as the
  // tool's size report counts them from packing.csv and events.csv. A
  // generation-0 event of a parent that is no original must make it fail.
  std::tie(rc, text) = check_with_tool(dir, "broken_by_size.py", "--where");
  EXPECT_EQ(rc, 0) << text;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(text, m, std::regex(R"((\d+) originals at the start of the shear, (\d+) broke)"))) << text;
  const int originals = std::stoi(m[1]), broke = std::stoi(m[2]);
  ASSERT_GT(broke, 0) << text;
  ASSERT_TRUE(std::regex_search(text, m, std::regex(R"(where the (\d+) originals that broke)"))) << text;
  EXPECT_EQ(std::stoi(m[1]), broke) << text;
  for (const char* split : {"by height, bottom to top: ([^\n]*)", "by distance from the axis: ([^\n]*)"}) {
    ASSERT_TRUE(std::regex_search(text, m, std::regex(split))) << text;
    const std::string cells = m[1];
    int b = 0, n = 0, parts = 0;
    const std::regex cell(R"((\d+) of (\d+) \()");
    for (auto it = std::sregex_iterator(cells.begin(), cells.end(), cell); it != std::sregex_iterator(); ++it, ++parts) {
      b += std::stoi((*it)[1]);
      n += std::stoi((*it)[2]);
    }
    EXPECT_EQ(parts, std::string(split).find("height") != std::string::npos ? 4 : 3) << cells;
    EXPECT_EQ(b, broke) << cells;
    EXPECT_EQ(n, originals) << cells;
  }
  {
    const fs::path ev = dir / "out" / "events.csv";
    std::ifstream ein(ev);
    std::string head, line, gen0;
    std::getline(ein, head);
    while (std::getline(ein, line))
      if (gen0.empty() && line.find(",shear,") != std::string::npos &&
          std::regex_search(line, std::regex(R"(^[^,]*,[^,]*,shear,\d+,[^,]*,0,max_contact_force,)")))
        gen0 = line;
    ein.close();
    ASSERT_FALSE(gen0.empty());
    std::ifstream whole(ev);
    const std::string kept((std::istreambuf_iterator<char>(whole)), std::istreambuf_iterator<char>());
    whole.close();
    const auto a = gen0.find(",shear,") + 7;
    std::ofstream(ev, std::ios::app) << gen0.substr(0, a) << "999999999" << gen0.substr(gen0.find(',', a)) << "\n";
    std::tie(rc, text) = check_with_tool(dir, "broken_by_size.py", "--where");
    EXPECT_NE(rc, 0) << text;
    EXPECT_NE(text.find("1 parents of the shear's generation-0 events are not originals"), std::string::npos) << text;
    std::ofstream(ev) << kept;
  }

  const fs::path resolved = dir / "out" / "config.resolved.yaml";
  std::ifstream rin(resolved);
  std::string cfg((std::istreambuf_iterator<char>(rin)), std::istreambuf_iterator<char>());
  rin.close();
  const auto at = cfg.find("theta_0: ");
  ASSERT_NE(at, std::string::npos);
  const auto end = cfg.find('\n', at);
  const double theta = std::stod(cfg.substr(at + 9, end - at - 9));
  const double lower = std::asin(std::sin(theta) * std::sqrt(0.95 * top));
  cfg.replace(at, end - at, fmt::format("theta_0: {:.17g}", lower));
  std::ofstream(resolved) << cfg;
  std::tie(rc, text) = check_with_tool(dir, "broken_by_size.py", "--loads");
  EXPECT_NE(rc, 0) << text;
  EXPECT_EQ(count(text, " touching: F ~ d^"), frames) << text;
  EXPECT_LT(count(text, ", 0 breakable at or above F'"), frames) << text;
  // The tool prints 6 decimals of the largest, so the expected value is taken to 1e-5.
  EXPECT_NEAR(largest(text), 1 / 0.95, 1e-5) << text;
  fs::remove_all(dir);
}

TEST(VtkRun, DefaultsWriteNeitherAndTheResolvedConfigSaysSo) {
  const fs::path dir = scratch("defaults");
  ASSERT_EQ(run_file(dir, kTinyRun), 0);
  EXPECT_TRUE(fs::exists(dir / "out" / "particles.pvd"));
  EXPECT_FALSE(fs::exists(dir / "out" / "force_chains.pvd"));
  EXPECT_FALSE(fs::exists(dir / "out" / "section.pvd"));
  EXPECT_FALSE(fs::exists(dir / "out" / "vtk" / "force_chains_000000.vtp"));
  const YAML::Node r = YAML::LoadFile((dir / "out" / "config.resolved.yaml").string());
  EXPECT_FALSE(r["output"]["force_chains"].as<bool>());
  EXPECT_FALSE(r["output"]["section"].as<bool>());
  fs::remove_all(dir);
}

TEST(VtkRun, SectionDefaultsComeFromTheMeanDiameter) {
  const fs::path dir = scratch("section_default");
  ASSERT_EQ(run_file(dir, tiny_with_output("output: {section: true}\n")), 0);
  const auto sections = pvd_files(dir / "out" / "section.pvd");
  ASSERT_EQ(sections.size(), 5u);
  // The generated diameters: the mean is between the sieve sizes.
  auto img = read_vti(dir / "out" / sections.front());
  double sp[3];
  img->GetSpacing(sp);
  EXPECT_GT(sp[0], 1e-3);
  EXPECT_LT(sp[0], 1.2e-3);
  EXPECT_NEAR(img->GetFieldData()->GetArray("width")->GetTuple1(0), 2 * sp[0], 1e-15);
  // Every frame shares the first frame's grid spacing.
  auto last = read_vti(dir / "out" / sections.back());
  double sp_last[3];
  last->GetSpacing(sp_last);
  EXPECT_EQ(sp_last[0], sp[0]);
  const YAML::Node r = YAML::LoadFile((dir / "out" / "config.resolved.yaml").string());
  EXPECT_EQ(r["output"]["section"]["spacing"].as<double>(), 0.0);
  fs::remove_all(dir);
}

TEST(VtkRun, BadOutputKeysAreErrorsAtTheirLine) {
  const fs::path dir = scratch("bad");
  auto error_of = [&](const std::string& output) -> std::string {
    std::ofstream(dir / "run.yaml") << tiny_with_output(output);
    try {
      load_run_spec(dir / "run.yaml", test::registry());
    } catch (const config::ConfigError& e) {
      return e.what();
    }
    return "";
  };
  // The output line follows kTinyRun's lines.
  const int line = 1 + static_cast<int>(std::count(kTinyRun, kTinyRun + std::strlen(kTinyRun), '\n'));
  std::string e = error_of("output: {section: 3}\n");
  EXPECT_NE(e.find(fmt::format("run.yaml:{}:", line)), std::string::npos) << e;
  EXPECT_NE(e.find("output.section must be true, false or a map {spacing, width}"), std::string::npos) << e;
  e = error_of("output: {section: {spacng: 1 mm}}\n");
  EXPECT_NE(e.find("unknown key 'spacng'"), std::string::npos) << e;
  EXPECT_NE(e.find("did you mean 'spacing'"), std::string::npos) << e;
  e = error_of("output: {section: {width: -1 mm}}\n");
  EXPECT_NE(e.find("width"), std::string::npos) << e;
  e = error_of("output: {section: {spacing: 1 kg}}\n");
  EXPECT_NE(e.find("spacing"), std::string::npos) << e;
  e = error_of("output: {vtk: false, force_chains: true}\n");
  EXPECT_NE(e.find(fmt::format("run.yaml:{}:", line)), std::string::npos) << e;
  EXPECT_NE(e.find("force_chains needs `vtk: true`"), std::string::npos) << e;
  e = error_of("output: {vtk: false, section: true}\n");
  EXPECT_NE(e.find("section needs `vtk: true`"), std::string::npos) << e;
  e = error_of("output: {force_chains: maybe}\n");
  EXPECT_NE(e.find("force_chains"), std::string::npos) << e;
  EXPECT_EQ(error_of("output: {force_chains: false, section: false}\n"), "");
  fs::remove_all(dir);
}

// The Eq. 6 particle stress, computed when a stress criterion is loaded, goes
// into the particle file as a tensor with its p and q. Two spheres pressed
// along x: sigma_xx = F (R - delta/2) / V on each (compression positive),
// every other component 0, so p = sigma_xx / 3 and q = sigma_xx.
TEST(VtkParticles, StressTensorOfAStressCriterionIsWritten) {
  Simulation sim;
  const double R = 1e-3, delta = 2e-5;
  sim.add_particle(sphere(Vec3::Zero(), R));
  sim.add_particle(sphere(Vec3(2 * R - delta, 0, 0), R));
  auto& reg = test::registry();
  const auto& info = reg.find(PluginKind::Criterion, "von_mises").info;
  BreakageSetup b;
  b.criterion = reg.make_criterion("von_mises", config::validate(YAML::Load("{sigma_0: 1e30 Pa}"), info.params,
                                                                 "<test>", "von_mises"));
  const auto& linfo = reg.find(PluginKind::Layout, "dfm").info;
  b.layout = reg.make_layout("dfm", config::validate(YAML::Load("{}"), linfo.params, "<test>", "dfm"));
  b.criterion_name = "von_mises";
  b.layout_name = "dfm";
  sim.set_breakage(b);
  sim.init();
  ASSERT_EQ(sim.particle_stress().size(), 2u);
  const double F = hertz(sim.settings().material, R / 2, delta);
  const double sxx = F * (R - delta / 2) / (4.0 / 3.0 * std::numbers::pi * R * R * R);

  const fs::path d = scratch("stress");
  io::ParticleVtkOptions o;
  o.stress = &sim.particle_stress();
  io::write_particles_vtp(d / "p.vtp", sim.particles, o);
  auto pd = read_vtp(d / "p.vtp");
  vtkDataArray* t = pd->GetPointData()->GetArray("stress");
  vtkDataArray* sp = pd->GetPointData()->GetArray("stress_p");
  vtkDataArray* sq = pd->GetPointData()->GetArray("stress_q");
  ASSERT_TRUE(t && sp && sq);
  ASSERT_EQ(t->GetNumberOfComponents(), 9);
  for (vtkIdType i = 0; i < 2; ++i) {
    for (int c = 0; c < 9; ++c) EXPECT_NEAR(t->GetComponent(i, c), c == 0 ? sxx : 0.0, 1e-9 * sxx) << i << " " << c;
    EXPECT_NEAR(sp->GetComponent(i, 0), sxx / 3, 1e-9 * sxx);
    EXPECT_NEAR(sq->GetComponent(i, 0), sxx, 1e-9 * sxx);
  }
  std::printf("[ measured ] two spheres pressed by %.4g N: sigma_xx %.6g Pa by hand, %.6g Pa read back\n", F, sxx,
              t->GetComponent(0, 0));
  // One tensor per particle or nothing.
  std::vector<Mat3> one(1, Mat3::Zero());
  o.stress = &one;
  EXPECT_THROW(io::write_particles_vtp(d / "q.vtp", sim.particles, o), std::invalid_argument);
  fs::remove_all(d);
}
