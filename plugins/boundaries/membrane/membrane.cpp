// A flexible lateral membrane for drained triaxial tests: a triangulated
// cylinder of linear (St Venant-Kirchhoff) membrane elements, pushed onto the
// specimen by a confining pressure, its node rings at the ends following two
// platens axially.
//
// Mechanics, per step (advance):
//   node force = -p (A_t / 3) n_t over the node's triangles  (pressure, inward)
//              + constant-strain-triangle forces             (membrane elasticity)
//              + last step's particle reactions, split by the barycentric
//                weights of each contact point               (coupling)
//   v <- (v + dt f / m) / (1 + c dt),  x <- x + dt v         (semi-implicit Euler,
//                                                              implicit viscous damping)
// The element works with the Green strain and the second Piola-Kirchhoff
// stress resultant S = k/(1-nu^2) [(1-nu) E + nu tr(E) I], k = E_m t, so rigid
// rotations of a triangle cost nothing and the small-strain stiffness is k
// in every in-plane direction. Thin-cylinder check (ends held axially, so
// eps_z = 0): hoop S = p R  =>  dR = p R^2 (1 - nu^2) / k.
//
// End rings: z follows the platens, x and y are free (the membrane can slide
// in and out over the platen edge). Interior nodes are free in all directions.
#include <frmdem/plugin/plugin.hpp>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <span>

namespace frmdem {
namespace {

using namespace config;
using Mat32 = Eigen::Matrix<double, 3, 2>;

constexpr double kTwoPi = 2 * std::numbers::pi;

// Closest point of triangle abc to p (Ericson, Real-Time Collision Detection
// 5.1.5). Returns the barycentric weights; `feature` is 0 for the face, 1/2/3
// for edges ab/bc/ca, 4/5/6 for vertices a/b/c.
Vec3 closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, int& feature) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) { feature = 4; return {1, 0, 0}; }
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) { feature = 5; return {0, 1, 0}; }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    feature = 1;
    return {1 - v, v, 0};
  }
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) { feature = 6; return {0, 0, 1}; }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    feature = 3;
    return {1 - w, 0, w};
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    feature = 2;
    return {0, 1 - w, w};
  }
  const double denom = 1 / (va + vb + vc);
  const double v = vb * denom, w = vc * denom;
  feature = 0;
  return {1 - v - w, v, w};
}

// Distance from the origin to segment ab in the plane.
double dist_to_segment_2d(double ax, double ay, double bx, double by) {
  const double ex = bx - ax, ey = by - ay;
  const double l2 = ex * ex + ey * ey;
  const double t = l2 > 0 ? std::clamp(-(ax * ex + ay * ey) / l2, 0.0, 1.0) : 0.0;
  const double qx = ax + t * ex, qy = ay + t * ey;
  return std::sqrt(qx * qx + qy * qy);
}

class Membrane final : public Boundary {
 public:
  explicit Membrane(const Params& p) {
    radius0_ = p.quantity("radius");
    if (radius0_ <= 0) p.fail("radius", "the radius of a membrane must be positive");
    const auto c = p.quantities("center");
    cx_ = c[0];
    cy_ = c[1];
    nseg_ = static_cast<int>(p.integer("segments"));
    nring_ = static_cast<int>(p.integer("rings"));
    friction_ = p.quantity("friction");
    k_ = p.quantity("stiffness");
    nu_ = p.quantity("poisson");
    rho_a_ = p.quantity("areal_density");
    zeta_ = p.quantity("damping");
    sealed_ = p.string("ends") == "sealed";
    if (k_ <= 0) p.fail("stiffness", "the membrane stiffness must be positive");
    if (rho_a_ <= 0) p.fail("areal_density", "the membrane needs a positive mass per area");
    const std::string hb = p.string("height_between");
    const auto comma = hb.find(',');
    if (comma == std::string::npos)
      p.fail("height_between", "expected two platen names separated by a comma, e.g. \"bottom, top\"");
    auto trim = [](std::string s) {
      s.erase(0, s.find_first_not_of(" \t"));
      s.erase(s.find_last_not_of(" \t") + 1);
      return s;
    };
    bottom_ = trim(hb.substr(0, comma));
    top_ = trim(hb.substr(comma + 1));
    if (bottom_.empty() || top_.empty() || bottom_ == top_)
      p.fail("height_between", "expected two different platen names, e.g. \"bottom, top\"");
    hb_where_ = p.where("height_between");
  }

  void init(const BoundaryContext& ctx, const Particles&) override {
    ctx_ = ctx;
    for (const auto& n : {bottom_, top_})
      if (!ctx.exists(n) || std::isnan(ctx.geometry_of(n, "z")))
        throw ConfigError(hb_where_, "height_between: '" + n + "' is not a platen of this run");
    zb_ = ctx.geometry_of(bottom_, "z");
    zt_ = ctx.geometry_of(top_, "z");
    if (!(zt_ > zb_))
      throw ConfigError(hb_where_, "height_between: the second platen ('" + top_ + "') must be above the first");
    build_mesh();
  }

  void control(const Params& c) override {
    // "servo" and `stress` are the servo boundaries' words, so swapping the plugin
    // type is the only change: in mode servo the applied pressure is regulated
    // so that the radial stress the particles feel (pressure plus the
    // membrane's own tension) equals the target, as sigma_3 of a servo cylinder.
    servo_ = c.string("mode") == "servo";
    servo_integral_ = c.quantity("servo_integral");
    const std::string mode = servo_ ? std::string("pressure") : c.string("mode");
    if (c.given("stress") && c.given("pressure")) c.fail("stress", "give pressure or stress, not both");
    const double target = c.given("stress") ? c.quantity("stress") : c.quantity("pressure");
    // The stress-free shape is the one the membrane has when it is released
    // from a mould (fixed -> pressure): it is fitted onto the prepared specimen.
    if (mode == "pressure" && mode_ == "fixed" && !x_.empty()) {
      x_ref_ = x_;
      for (auto& v : v_) v.setZero();
      build_reference();
    }
    if (mode == "fixed" && mode_ != "fixed" && !x_.empty()) take_fractions();
    mode_ = mode;
    p_from_ = p_applied_;
    p_target_ = mode_ == "pressure" ? target : 0.0;
    ramp_ = c.quantity("ramp");
    ramp_t_ = 0;
    // In servo mode the integral control raises the pressure from where it was:
    // a mould released at once under the full pressure would punch through the grains.
    if (ramp_ <= 0 && !servo_) p_applied_ = p_target_;
  }

  void advance(const StepInfo& s) override {
    const double dt = s.dt;
    const double zb = ctx_.geometry_of(bottom_, "z"), zt = ctx_.geometry_of(top_, "z");
    if (ramp_ > 0 && ramp_t_ < ramp_) {
      ramp_t_ += dt;
      p_applied_ = p_from_ + (p_target_ - p_from_) * std::min(1.0, ramp_t_ / ramp_);
    } else if (servo_ && mode_ == "pressure" && contacts_ > 0 && area_p_ > 0) {
      // Integral control on the measured radial contact stress.
      p_applied_ = std::max(0.0, p_applied_ + servo_integral_ * (p_target_ - radial_force_ / area_p_));
    }
    const std::size_t nn = x_.size(), top0 = nn - nseg_;
    if (mode_ == "fixed") {
      // A rigid mould whose rings stretch with the platens.
      for (std::size_t a = 0; a < nn; ++a) {
        const double z = zb + frac_[a] * (zt - zb);
        v_[a] = Vec3(0, 0, dt > 0 ? (z - x_[a].z()) / dt : 0.0);
        x_[a].z() = z;
      }
    } else {
      internal_forces();
      const double c = 2 * zeta_ * breathing_omega();
      for (std::size_t a = 0; a < nn; ++a) {
        const Vec3 fa = f_[a] + fc_[a];
        // The nodes are far lighter than the grains they touch, and their contact
        // forces lag a step: mass scaling keeps k_contact dt^2 / m at 1/4 or
        // below (the membrane's own inertia does not matter quasi-statically).
        const double m = std::max(mass_[a], 4 * kc_[a] * dt * dt);
        // Damp the node on its grains too, or the scaled mass rings on the contact springs.
        const double ca = std::max(c, 2 * zeta_ * std::sqrt(kc_[a] / m));
        v_[a] = (v_[a] + (dt / m) * fa) / (1 + ca * dt);
        if (a < static_cast<std::size_t>(nseg_) || a >= top0) {
          const double z = a < static_cast<std::size_t>(nseg_) ? zb : zt;
          // Sealed to the end caps, as a laboratory membrane is with O-rings, or free
          // to slide over them (then grains can squeeze out at the ends).
          if (sealed_) v_[a].head<2>().setZero();
          v_[a].z() = dt > 0 ? (z - x_[a].z()) / dt : 0.0;
          x_[a].head<2>() += dt * v_[a].head<2>();
          x_[a].z() = z;
        } else {
          x_[a] += dt * v_[a];
        }
      }
    }
    zb_ = zb;
    zt_ = zt;
    refresh();
  }

  void detect(const Particles& p, WallContacts& out) override {
    first_contact_ = out.size();
    cpart_.clear();
    ctri_.clear();
    cw_.clear();
    const std::size_t n = p.size();
    // A triangle lies in every bin its range touches: the stamps test it once per sphere.
    auto fresh = [this](std::uint32_t t) {
      if (stamp_[t] == query_) return false;
      stamp_[t] = query_;
      return true;
    };
    auto record = [this](Index i, std::uint32_t t, const Vec3& w) {
      cpart_.push_back(i);
      ctri_.push_back(t);
      cw_.push_back(w);
    };
    for (std::size_t i = 0; i < n; ++i) {
      ++query_;
      contacts_of(static_cast<Index>(i), p.pos[i], p.radius[i], fresh, record, cand_, accepted_, out);
    }
  }

  // The same query on the current facet bins, so a particle that did not exist
  // at the last detect is found as well. No stamps (they are state): a triangle
  // met in several bins is tested again and the copies dropped after the sort.
  void detect_some(const Particles& p, std::span<const Index> which, WallContacts& out) const override {
    std::vector<Candidate> cand;
    std::vector<std::size_t> accepted;
    auto every = [](std::uint32_t) { return true; };
    auto none = [](Index, std::uint32_t, const Vec3&) {};
    for (const Index i : which) contacts_of(i, p.pos[i], p.radius[i], every, none, cand, accepted, out);
  }

  void reactions(const WallContacts& c, const Particles& p) override {
    for (auto& f : fc_) f.setZero();
    for (auto& k : kc_) k = 0;
    Vec3 total = Vec3::Zero();
    double radial = 0;
    for (std::size_t k = first_contact_; k < c.size(); ++k) {
      const std::size_t m = k - first_contact_;
      const Vec3 fm = -c.force[k];  // on the membrane
      total += fm;
      const auto& tri = tri_[c.facet[k]];
      // A contact detect did not record (e.g. appended from detect_some): weights from its point.
      const Vec3 w = m < cpart_.size() && cpart_[m] == c.particle[k] && ctri_[m] == c.facet[k]
                         ? cw_[m]
                         : weights_at(c.facet[k], p.pos[c.particle[k]] -
                                                      (p.radius[c.particle[k]] - c.overlap[k]) * c.normal[k]);
      for (int a = 0; a < 3; ++a) {
        const Vec3 fa = w[a] * fm;
        fc_[tri[a]] += fa;
        // Contact stiffness passed to the node, dF/d(delta) = 3/2 F_n / delta (Hertz).
        const double fn = c.force[k].dot(c.normal[k]);
        if (fn > 0 && c.overlap[k] > 0) kc_[tri[a]] += w[a] * 1.5 * fn / c.overlap[k];
        radial += fa.head<2>().dot(er_[tri[a]]);  // outward radial push, at the node it is passed to
      }
    }
    force_ = total;
    radial_force_ = radial;
    contacts_ = c.size() - first_contact_;
  }

  BoundaryState state() const override {
    BoundaryState s;
    s.mode = mode_;
    s.position = Vec3(cx_, cy_, zb_);
    s.force = force_;
    s.area = area_p_;
    s.stress = area_p_ > 0 ? radial_force_ / area_p_ : 0.0;
    s.target_stress = mode_ == "pressure" ? p_target_ : 0.0;
    s.contacts = contacts_;
    s.geometry = {{"radius", mean_radius_}, {"volume", volume_},        {"height", zt_ - zb_},
                  {"x", cx_},               {"y", cy_},                {"radial_force", radial_force_},
                  {"pressure", p_applied_}, {"min_radius", min_radius_}, {"max_radius", max_radius_},
                  {"membrane_stress", membrane_stress_}};
    return s;
  }

  double geometry(const std::string& key) const override {
    // Before init (another boundary may ask first) the mesh is the stated radius.
    if (key == "radius") return x_.empty() ? radius0_ : mean_radius_;
    if (x_.empty() && (key == "volume" || key == "height")) return Boundary::geometry(key);
    if (key == "volume") return volume_;
    if (key == "height") return zt_ - zb_;
    if (key == "x") return cx_;
    if (key == "y") return cy_;
    return Boundary::geometry(key);
  }

  double friction() const override { return friction_; }

  // Explicit stability of the elastic network. Irons' element bound: the
  // largest eigenvalue of M^-1 K is at most the largest element value,
  // lambda_e <= trace(K_e) / (rho_A A_e / 3), trace(K_e) = A_e (D11 + D33)
  // sum_a |grad N_a|^2. Half of 2/omega leaves room for strain stiffening.
  double stable_dt() const override {
    if (dm_inv_.empty()) return std::numeric_limits<double>::infinity();
    const double d11 = k_ / (1 - nu_ * nu_), d33 = k_ / (2 * (1 + nu_));
    double lmax = 0;
    for (const auto& dmi : dm_inv_) {
      const Eigen::Vector2d g1 = dmi.row(0).transpose(), g2 = dmi.row(1).transpose();
      const double sum = g1.squaredNorm() + g2.squaredNorm() + (g1 + g2).squaredNorm();
      lmax = std::max(lmax, 3 * (d11 + d33) * sum / rho_a_);
    }
    return 0.5 * 2 / std::sqrt(lmax);
  }

  void mesh(SurfaceMesh& out) const override {
    const Index base = static_cast<Index>(out.points.size());
    out.points.insert(out.points.end(), x_.begin(), x_.end());
    for (const auto& t : tri_) out.triangles.push_back({base + t[0], base + t[1], base + t[2]});
  }

  SavedState save() const override {
    SavedState s;
    auto flat = [](const std::vector<Vec3>& v) {
      std::vector<double> f;
      f.reserve(3 * v.size());
      for (const auto& a : v) f.insert(f.end(), {a.x(), a.y(), a.z()});
      return f;
    };
    s.set("mode", mode_);
    s.set("positions", flat(x_));
    s.set("velocities", flat(v_));
    s.set("reference", flat(x_ref_));
    s.set("contact_forces", flat(fc_));
    s.set("fractions", frac_);
    s.set("pressure", std::vector<double>{p_applied_, p_from_, p_target_, ramp_, ramp_t_});
    // The reactions of the last force pass, which the next advance reads.
    s.set("contact_stiffness", kc_);
    s.set("force", force_);
    s.set("radial_force", radial_force_);
    s.set("contacts", std::uint64_t(contacts_));
    return s;
  }

  void load(const SavedState& s) override {
    auto unflat = [this](const std::vector<double>& f, std::vector<Vec3>& v) {
      if (f.size() != 3 * x_.size()) throw std::runtime_error("membrane: saved mesh has a different node count");
      for (std::size_t a = 0; a < v.size(); ++a) v[a] = Vec3(f[3 * a], f[3 * a + 1], f[3 * a + 2]);
    };
    mode_ = s.text("mode");
    unflat(s.numbers("positions"), x_);
    unflat(s.numbers("velocities"), v_);
    unflat(s.numbers("reference"), x_ref_);
    unflat(s.numbers("contact_forces"), fc_);
    frac_ = s.numbers("fractions");
    const auto& pr = s.numbers("pressure");
    if (pr.size() != 5) throw std::runtime_error("membrane: saved pressure record is not 5 numbers");
    p_applied_ = pr[0], p_from_ = pr[1], p_target_ = pr[2], ramp_ = pr[3], ramp_t_ = pr[4];
    kc_ = s.numbers("contact_stiffness");
    if (kc_.size() != x_.size()) throw std::runtime_error("membrane: saved contact stiffness has a different node count");
    force_ = s.vec3("force");
    radial_force_ = s.number("radial_force");
    contacts_ = static_cast<std::size_t>(s.integer("contacts"));
    zb_ = x_.front().z();
    zt_ = x_.back().z();
    build_reference();
    refresh();
  }

 private:
  struct Candidate {
    std::uint32_t tri;
    int feature;
    Vec3 w;
    double dist;
    Vec3 q;
  };

  std::size_t node(int i, int j) const { return static_cast<std::size_t>(j) * nseg_ + ((i % nseg_) + nseg_) % nseg_; }

  void build_mesh() {
    const std::size_t nn = static_cast<std::size_t>(nseg_) * (nring_ + 1);
    x_.resize(nn);
    for (int j = 0; j <= nring_; ++j)
      for (int i = 0; i < nseg_; ++i) {
        const double th = kTwoPi * i / nseg_;
        x_[node(i, j)] = Vec3(cx_ + radius0_ * std::cos(th), cy_ + radius0_ * std::sin(th),
                              zb_ + (zt_ - zb_) * j / nring_);
      }
    tri_.clear();
    // Quad (i, j) -> triangles 2q and 2q+1, counter-clockwise seen from outside.
    for (int j = 0; j < nring_; ++j)
      for (int i = 0; i < nseg_; ++i) {
        const auto a = static_cast<Index>(node(i, j)), b = static_cast<Index>(node(i + 1, j)),
                   c = static_cast<Index>(node(i + 1, j + 1)), d = static_cast<Index>(node(i, j + 1));
        tri_.push_back({a, b, c});
        tri_.push_back({a, c, d});
      }
    node_tri_start_.assign(nn + 1, 0);
    for (const auto& t : tri_)
      for (const Index a : t) ++node_tri_start_[a + 1];
    for (std::size_t a = 0; a < nn; ++a) node_tri_start_[a + 1] += node_tri_start_[a];
    node_tri_.resize(node_tri_start_.back());
    std::vector<std::uint32_t> fill(node_tri_start_.begin(), node_tri_start_.end() - 1);
    for (std::size_t t = 0; t < tri_.size(); ++t)
      for (const Index a : tri_[t]) node_tri_[fill[a]++] = static_cast<std::uint32_t>(t);
    v_.assign(nn, Vec3::Zero());
    f_.assign(nn, Vec3::Zero());
    fc_.assign(nn, Vec3::Zero());
    kc_.assign(nn, 0.0);
    er_.assign(nn, Eigen::Vector2d::Zero());
    x_ref_ = x_;
    take_fractions();
    build_reference();
    stamp_.assign(tri_.size(), 0);
    nth_ = nseg_;
    nz_ = nring_;
    refresh();
  }

  void take_fractions() {
    frac_.resize(x_.size());
    for (std::size_t a = 0; a < x_.size(); ++a) frac_[a] = (x_[a].z() - zb_) / (zt_ - zb_);
  }

  // Reference (stress-free) shape of each triangle in its own plane, and the lumped masses.
  void build_reference() {
    dm_inv_.resize(tri_.size());
    area0_.resize(tri_.size());
    mass_.assign(x_.size(), 0.0);
    for (std::size_t t = 0; t < tri_.size(); ++t) {
      const auto& tr = tri_[t];
      const Vec3 e1 = x_ref_[tr[1]] - x_ref_[tr[0]], e2 = x_ref_[tr[2]] - x_ref_[tr[0]];
      const Vec3 nrm = e1.cross(e2);
      const Vec3 u = e1.normalized(), w = nrm.normalized().cross(u);
      Eigen::Matrix2d dm;
      dm << e1.dot(u), e2.dot(u), e1.dot(w), e2.dot(w);
      dm_inv_[t] = dm.inverse();
      area0_[t] = 0.5 * nrm.norm();
      for (int a = 0; a < 3; ++a) mass_[tr[a]] += rho_a_ * area0_[t] / 3;
    }
  }

  // Breathing-mode frequency of the free cylinder (hoop stiffness k/(1-nu^2)
  // with eps_z = 0), the reference for the damping ratio.
  double breathing_omega() const { return std::sqrt(k_ / ((1 - nu_ * nu_) * rho_a_)) / radius0_; }

  // Pressure and elastic forces at the current positions into f_.
  void internal_forces() {
    for (auto& f : f_) f.setZero();
    const double lam = k_ * nu_ / (1 - nu_ * nu_), mu2 = k_ / (1 + nu_);
    const double p3 = p_applied_ / 3;
    double elastic_radial = 0;
    for (std::size_t t = 0; t < tri_.size(); ++t) {
      const auto& tr = tri_[t];
      const Vec3 x0 = x_[tr[0]];
      const Vec3 e1 = x_[tr[1]] - x0, e2 = x_[tr[2]] - x0;
      // Pressure: 1/3 of p A n on each corner, inward (n outward, |e1 x e2| = 2A).
      const Vec3 fp = -(0.5 * p3) * e1.cross(e2);
      Mat32 ds;
      ds.col(0) = e1;
      ds.col(1) = e2;
      const Mat32 F = ds * dm_inv_[t];
      const Eigen::Matrix2d E = 0.5 * (F.transpose() * F - Eigen::Matrix2d::Identity());
      const Eigen::Matrix2d S = lam * E.trace() * Eigen::Matrix2d::Identity() + mu2 * E;
      const Mat32 H = -area0_[t] * (F * S) * dm_inv_[t].transpose();
      // Radial pull of the tension on the corners (inward: squeezes the specimen).
      elastic_radial += -(H.col(0) + H.col(1)).head<2>().dot(er_[tr[0]]) + H.col(0).head<2>().dot(er_[tr[1]]) +
                        H.col(1).head<2>().dot(er_[tr[2]]);
      f_[tr[0]] += fp - H.col(0) - H.col(1);
      f_[tr[1]] += fp + H.col(0);
      f_[tr[2]] += fp + H.col(1);
    }
    membrane_stress_ = area_p_ > 0 ? -elastic_radial / area_p_ : 0.0;
  }

  // Geometry derived from the node positions: radial directions, measurements
  // and the (theta, z) bins of the triangles for detect.
  void refresh() {
    const std::size_t nn = x_.size();
    th_.resize(nn);
    double rsum = 0, rmin = std::numeric_limits<double>::infinity(), rmax = 0;
    double zmin = std::numeric_limits<double>::infinity(), zmax = -zmin;
    for (std::size_t a = 0; a < nn; ++a) {
      const double dx = x_[a].x() - cx_, dy = x_[a].y() - cy_;
      const double r = std::sqrt(dx * dx + dy * dy);
      er_[a] = r > 0 ? Eigen::Vector2d(dx / r, dy / r) : Eigen::Vector2d::Zero();
      th_[a] = std::atan2(dy, dx);
      rsum += r;
      rmin = std::min(rmin, r);
      rmax = std::max(rmax, r);
      zmin = std::min(zmin, x_[a].z());
      zmax = std::max(zmax, x_[a].z());
    }
    mean_radius_ = rsum / nn;
    min_radius_ = rmin;
    max_radius_ = rmax;

    const std::size_t nt = tri_.size();
    tnormal_.resize(nt);
    trho_.resize(nt);
    tz_.resize(nt);
    tth_.resize(nt);
    double vol = 0, ap = 0, skip = std::numeric_limits<double>::infinity();
    for (std::size_t t = 0; t < nt; ++t) {
      const auto& tr = tri_[t];
      const Vec3 &a = x_[tr[0]], &b = x_[tr[1]], &c = x_[tr[2]];
      const Vec3 av = 0.5 * (b - a).cross(c - a);  // area vector, outward
      tnormal_[t] = av.normalized();
      // Divergence theorem with F = (x, y, 0) / 2: the platen planes add nothing.
      const Vec3 cen = (a + b + c) / 3;
      vol += 0.5 * ((cen.x() - cx_) * av.x() + (cen.y() - cy_) * av.y());
      for (int k = 0; k < 3; ++k) ap += av.head<2>().dot(er_[tr[k]]) / 3;
      const double ax = a.x() - cx_, ay = a.y() - cy_, bx = b.x() - cx_, by = b.y() - cy_, qx = c.x() - cx_,
                   qy = c.y() - cy_;
      // Closest approach of the triangle to the axis (its xy shadow does not contain the axis).
      const double rmin_t = std::min({dist_to_segment_2d(ax, ay, bx, by), dist_to_segment_2d(bx, by, qx, qy),
                                      dist_to_segment_2d(qx, qy, ax, ay)});
      trho_[t] = rmin_t;
      skip = std::min(skip, rmin_t);
      tz_[t] = {std::min({a.z(), b.z(), c.z()}), std::max({a.z(), b.z(), c.z()})};
      // Angular range from the corners, unwrapped around the first one.
      const double t0 = th_[tr[0]];
      const double d1 = std::remainder(th_[tr[1]] - t0, kTwoPi), d2 = std::remainder(th_[tr[2]] - t0, kTwoPi);
      tth_[t] = {t0 + std::min({0.0, d1, d2}), t0 + std::max({0.0, d1, d2})};
    }
    volume_ = vol;
    area_p_ = ap;
    rho_skip_ = skip;

    // Bins: nth_ x nz_ cells over [0, 2 pi) x [zmin, zmax]; a triangle goes in every cell its range touches.
    zlo_ = zmin;
    dz_ = std::max(zmax - zmin, 1e-12) / nz_;
    dth_ = kTwoPi / nth_;
    const double dth = dth_;
    bin_start_.assign(static_cast<std::size_t>(nth_) * nz_ + 1, 0);
    auto for_cells = [&](std::size_t t, auto&& fn) {
      const int j0 = std::clamp(static_cast<int>(std::floor((tz_[t][0] - zlo_) / dz_)), 0, nz_ - 1);
      const int j1 = std::clamp(static_cast<int>(std::floor((tz_[t][1] - zlo_) / dz_)), 0, nz_ - 1);
      int i0 = static_cast<int>(std::floor(tth_[t][0] / dth)), i1 = static_cast<int>(std::floor(tth_[t][1] / dth));
      if (i1 - i0 >= nth_ || tth_[t][1] - tth_[t][0] > std::numbers::pi) { i0 = 0; i1 = nth_ - 1; }
      for (int j = j0; j <= j1; ++j)
        for (int i = i0; i <= i1; ++i) fn(j * nth_ + ((i % nth_) + nth_) % nth_);
    };
    for (std::size_t t = 0; t < nt; ++t) for_cells(t, [&](int b) { ++bin_start_[b + 1]; });
    for (std::size_t b = 1; b < bin_start_.size(); ++b) bin_start_[b] += bin_start_[b - 1];
    bin_tri_.resize(bin_start_.back());
    bin_fill_.assign(bin_start_.begin(), bin_start_.end() - 1);
    for (std::size_t t = 0; t < nt; ++t)
      for_cells(t, [&](int b) { bin_tri_[bin_fill_[b]++] = static_cast<std::uint32_t>(t); });
  }

  // The contacts of one sphere with the facets, through the (theta, z) bins of
  // the current mesh: the one per-particle test of detect and detect_some.
  // fresh(t): is triangle t new in this query; record(i, t, w): each contact
  // pushed, with its barycentric weights. Both are inlined (templates).
  template <class Fresh, class Record>
  void contacts_of(Index i, const Vec3& c, double r, Fresh&& fresh, Record&& record, std::vector<Candidate>& cand,
                   std::vector<std::size_t>& accepted, WallContacts& out) const {
    const double dx = c.x() - cx_, dy = c.y() - cy_;
    const double rho = std::sqrt(dx * dx + dy * dy);
    if (rho + r <= rho_skip_) return;  // deep inside: no triangle within reach
    const double z0 = c.z() - r, z1 = c.z() + r;
    if (z1 < zlo_ || z0 > zlo_ + dz_ * nz_) return;
    const int jz0 = std::clamp(static_cast<int>(std::floor((z0 - zlo_) / dz_)), 0, nz_ - 1);
    const int jz1 = std::clamp(static_cast<int>(std::floor((z1 - zlo_) / dz_)), 0, nz_ - 1);
    int it0 = 0, it1 = nth_ - 1;
    if (rho > r) {
      const double th = std::atan2(dy, dx), half = std::asin(r / rho);
      it0 = static_cast<int>(std::floor((th - half) / dth_));
      it1 = static_cast<int>(std::floor((th + half) / dth_));
      if (it1 - it0 >= nth_) { it0 = 0; it1 = nth_ - 1; }
    }
    cand.clear();
    for (int jz = jz0; jz <= jz1; ++jz)
      for (int it = it0; it <= it1; ++it) {
        const int b = jz * nth_ + ((it % nth_) + nth_) % nth_;
        for (std::uint32_t q = bin_start_[b]; q < bin_start_[b + 1]; ++q) {
          const std::uint32_t t = bin_tri_[q];
          if (fresh(t)) test_triangle(t, c, r, rho, z0, z1, cand);
        }
      }
    if (!cand.empty()) accept_candidates(i, c, r, cand, accepted, record, out);
  }

  void test_triangle(std::uint32_t t, const Vec3& c, double r, double rho, double z0, double z1,
                     std::vector<Candidate>& cand) const {
    if (z1 < tz_[t][0] || z0 > tz_[t][1] || rho + r <= trho_[t]) return;
    const auto& tr = tri_[t];
    const Vec3& a = x_[tr[0]];
    const double s = (c - a).dot(tnormal_[t]);
    if (s >= 0 || -s >= r) return;  // outer side, or the plane is out of reach
    int feature = 0;
    const Vec3 w = closest_on_triangle(c, a, x_[tr[1]], x_[tr[2]], feature);
    const Vec3 q = w[0] * a + w[1] * x_[tr[1]] + w[2] * x_[tr[2]];
    const double d = (c - q).norm();
    if (d >= r || d == 0) return;
    cand.push_back({t, feature, w, d, q});
  }

  // One contact per touched feature. A face contact always counts. An edge or
  // corner contact counts only when the centre lies in that feature's normal
  // cone, i.e. every triangle sharing the feature has its closest point there
  // too (otherwise a neighbouring face is nearer and the point is just part of
  // a flat or concave patch already touched), and only once: the lowest
  // triangle index reports it.
  template <class Record>
  void accept_candidates(Index i, const Vec3& c, double r, std::vector<Candidate>& cand,
                         std::vector<std::size_t>& accepted, Record&& record, WallContacts& out) const {
    std::sort(cand.begin(), cand.end(), [](const Candidate& a, const Candidate& b) { return a.tri < b.tri; });
    // Copies of one triangle (detect_some tests it once per bin) are identical.
    auto same = [](const Candidate& a, const Candidate& b) { return a.tri == b.tri; };
    cand.erase(std::unique(cand.begin(), cand.end(), same), cand.end());
    const double tol2 = 1e-18 * r * r;
    auto in_cone = [&](const Candidate& k) {
      const auto& tr = tri_[k.tri];
      const Index n1 = k.feature <= 3 ? tr[k.feature - 1] : tr[k.feature - 4];
      const Index n2 = k.feature <= 3 ? tr[k.feature % 3] : kNoIndex;
      for (std::uint32_t q = node_tri_start_[n1]; q < node_tri_start_[n1 + 1]; ++q) {
        const std::uint32_t t = node_tri_[q];
        const auto& o = tri_[t];
        if (t == k.tri || (n2 != kNoIndex && o[0] != n2 && o[1] != n2 && o[2] != n2)) continue;
        int f = 0;
        const Vec3 w = closest_on_triangle(c, x_[o[0]], x_[o[1]], x_[o[2]], f);
        if ((w[0] * x_[o[0]] + w[1] * x_[o[1]] + w[2] * x_[o[2]] - k.q).squaredNorm() > tol2) return false;
      }
      return true;
    };
    accepted.clear();
    for (std::size_t k = 0; k < cand.size(); ++k)
      if (cand[k].feature == 0) accepted.push_back(k);
    const std::size_t faces = accepted.size();
    for (std::size_t k = 0; k < cand.size(); ++k) {
      if (cand[k].feature == 0) continue;
      bool seen = false;
      for (std::size_t m = faces; m < accepted.size() && !seen; ++m)
        seen = (cand[accepted[m]].q - cand[k].q).squaredNorm() <= tol2;
      if (!seen && in_cone(cand[k])) accepted.push_back(k);
    }
    for (const std::size_t k : accepted) {
      const Candidate& m = cand[k];
      const auto& tr = tri_[m.tri];
      const Vec3 vw = m.w[0] * v_[tr[0]] + m.w[1] * v_[tr[1]] + m.w[2] * v_[tr[2]];
      out.push(i, r - m.dist, (c - m.q) / m.dist, vw, m.tri);
      record(i, m.tri, m.w);
    }
  }

  // Barycentric weights on triangle t of a point on it.
  Vec3 weights_at(std::uint32_t t, const Vec3& q) const {
    const auto& tr = tri_[t];
    int feature = 0;
    return closest_on_triangle(q, x_[tr[0]], x_[tr[1]], x_[tr[2]], feature);
  }

  // Parameters.
  BoundaryContext ctx_;
  double radius0_ = 0, cx_ = 0, cy_ = 0;
  int nseg_ = 48, nring_ = 24;
  double friction_ = 0, k_ = 0, nu_ = 0, rho_a_ = 0, zeta_ = 0;
  bool sealed_ = true;
  std::string bottom_, top_;
  Location hb_where_;
  // Control.
  std::string mode_ = "fixed";
  double p_applied_ = 0, p_from_ = 0, p_target_ = 0, ramp_ = 0, ramp_t_ = 0;
  bool servo_ = false;
  double servo_integral_ = 0.002;
  // Nodes.
  std::vector<Vec3> x_, v_, f_, fc_, x_ref_;
  std::vector<double> kc_;  // contact stiffness on each node, from the last reactions
  std::vector<double> mass_, frac_, th_;
  std::vector<Eigen::Vector2d> er_;
  // Triangles.
  std::vector<std::array<Index, 3>> tri_;
  std::vector<std::uint32_t> node_tri_start_, node_tri_;  // triangles around each node
  std::vector<Eigen::Matrix2d> dm_inv_;
  std::vector<double> area0_, trho_;
  std::vector<Vec3> tnormal_;
  std::vector<std::array<double, 2>> tz_, tth_;
  // Bins and per-query scratch (reused: no allocation per particle).
  int nth_ = 1, nz_ = 1;
  double zlo_ = 0, dz_ = 1, dth_ = kTwoPi, rho_skip_ = 0;
  std::vector<std::uint32_t> bin_start_, bin_fill_, bin_tri_;
  std::vector<std::uint64_t> stamp_;
  std::uint64_t query_ = 0;
  std::vector<Candidate> cand_;
  std::vector<std::size_t> accepted_;
  // Contacts of this step, for reactions.
  std::size_t first_contact_ = 0;
  std::vector<Index> cpart_;
  std::vector<std::uint32_t> ctri_;
  std::vector<Vec3> cw_;
  // Measurements.
  double zb_ = 0, zt_ = 0, mean_radius_ = 0, min_radius_ = 0, max_radius_ = 0, volume_ = 0, area_p_ = 0;
  double radial_force_ = 0, membrane_stress_ = 0;
  Vec3 force_ = Vec3::Zero();
  std::size_t contacts_ = 0;
};

PluginInfo info() {
  PluginInfo i;
  i.name = "membrane";
  i.kind = PluginKind::Boundary;
  i.version = "1.0";
  i.summary = "flexible triangulated cylindrical membrane under a confining pressure, ends following two platens";
  i.params = {
      quantity("radius", "m", std::nullopt, "initial (stress-free) radius of the node rings"),
      vector3("center", "m", "[0, 0, 0]", "axis position; x and y are used, the axis is z"),
      integer("segments", "48", "nodes around each ring"),
      integer("rings", "24", "element rows along the height (rings + 1 node rings)"),
      quantity("friction", "", "0", "particle-membrane Coulomb friction coefficient"),
      quantity("stiffness", "N/m", "420", "membrane Young's modulus x thickness (latex: 1.4 MPa x 0.3 mm)"),
      quantity("poisson", "", "0.5", "membrane Poisson ratio (rubber: 0.5)"),
      quantity("areal_density", "kg/m^2", "0.3", "membrane mass per area; raise it to scale the node masses up"),
      quantity("damping", "", "0.5", "viscous damping ratio of the membrane's breathing mode"),
      string("height_between", std::nullopt, "bottom and top platen names, \"bottom, top\"; the end rings follow their z"),
      choice("ends", {"sealed", "free"}, "sealed",
             "end rings sealed to the platens (as with O-rings) or free to slide radially over them"),
  };
  i.params[2].min = 3;
  i.params[3].min = 1;
  i.params[4].min = 0;
  i.params[6].min = 0;
  i.params[6].max = 0.5;
  i.params[8].min = 0;
  i.controls = {
      choice("mode", {"fixed", "pressure", "servo"}, "pressure",
             "fixed: a rigid mould stretching with the platens; pressure (or servo): flexible, loaded by `pressure`"),
      quantity("pressure", "Pa", "0", "confining pressure pushing the membrane inwards (negative: outwards)"),
      quantity("ramp", "s", "0", "time over which the applied pressure moves from its last value to `pressure`"),
      quantity("stress", "Pa", "0", "the same as `pressure` (the servo boundaries' name for it)"),
      quantity("servo_integral", "", "0.002", "mode servo: fraction of the stress error added to the pressure per step"),
  };
  i.controls[2].min = 0;
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_BOUNDARY_PLUGIN(frmdem::Membrane, frmdem::info)
