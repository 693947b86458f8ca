#include <frmdem/kernel/particles.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

namespace frmdem {

namespace {
template <class T>
void move_last_into(std::vector<T>& v, Index i) {
  v[i] = v.back();
  v.pop_back();
}
template <class T>
void apply_perm(std::vector<T>& v, const std::vector<Index>& perm, std::vector<T>& tmp) {
  tmp.resize(v.size());
  for (std::size_t k = 0; k < perm.size(); ++k) tmp[k] = v[perm[k]];
  v.swap(tmp);
}
}  // namespace

Index Particles::add(const ParticleInit& p) {
  if (!(p.radius > 0) || !(p.density > 0))
    throw std::invalid_argument("particle radius and density must be positive");
  Id pid = p.id == kNoId ? next_id_ : p.id;
  if (index_of_.count(pid)) throw std::invalid_argument("duplicate particle id " + std::to_string(pid));
  next_id_ = std::max(next_id_, pid + 1);
  const Index i = static_cast<Index>(id.size());
  pos.push_back(p.pos);
  pos0.push_back(p.pos);
  vel.push_back(p.vel);
  omega.push_back(p.omega);
  force.push_back(Vec3::Zero());
  torque.push_back(Vec3::Zero());
  radius.push_back(p.radius);
  density.push_back(p.density);
  mass.push_back(0);
  inv_mass.push_back(0);
  inv_inertia.push_back(0);
  strength.push_back(p.strength);
  born.push_back(p.born);
  material.push_back(p.material);
  generation.push_back(p.generation);
  flags.push_back(p.flags);
  id.push_back(pid);
  parent.push_back(p.parent);
  index_of_[pid] = i;
  update_mass(i);
  return i;
}

void Particles::replace(Index i, const ParticleInit& p) {
  if (i >= size()) throw std::out_of_range("particle index out of range");
  if (!(p.radius > 0) || !(p.density > 0))
    throw std::invalid_argument("particle radius and density must be positive");
  const Id pid = p.id == kNoId ? next_id_ : p.id;
  if (index_of_.count(pid)) throw std::invalid_argument("duplicate particle id " + std::to_string(pid));
  next_id_ = std::max(next_id_, pid + 1);
  index_of_.erase(id[i]);
  pos[i] = p.pos;
  pos0[i] = p.pos;
  vel[i] = p.vel;
  omega[i] = p.omega;
  force[i].setZero();
  torque[i].setZero();
  radius[i] = p.radius;
  density[i] = p.density;
  strength[i] = p.strength;
  born[i] = p.born;
  material[i] = p.material;
  generation[i] = p.generation;
  flags[i] = p.flags;
  id[i] = pid;
  parent[i] = p.parent;
  index_of_[pid] = i;
  update_mass(i);
}

void Particles::update_mass(Index i) {
  const double r = radius[i];
  const double m = sphere_volume(r) * density[i];
  mass[i] = m;
  const bool fixed = flags[i] & kFlagFixed;
  inv_mass[i] = fixed ? 0.0 : 1.0 / m;
  inv_inertia[i] = fixed ? 0.0 : 1.0 / (0.4 * m * r * r);
}

Index Particles::remove(Index i) {
  if (i >= size()) throw std::out_of_range("particle index out of range");
  index_of_.erase(id[i]);
  const Index last = static_cast<Index>(size() - 1);
  move_last_into(pos, i);
  move_last_into(pos0, i);
  move_last_into(vel, i);
  move_last_into(omega, i);
  move_last_into(force, i);
  move_last_into(torque, i);
  move_last_into(radius, i);
  move_last_into(density, i);
  move_last_into(mass, i);
  move_last_into(inv_mass, i);
  move_last_into(inv_inertia, i);
  move_last_into(strength, i);
  move_last_into(born, i);
  move_last_into(material, i);
  move_last_into(generation, i);
  move_last_into(flags, i);
  move_last_into(id, i);
  move_last_into(parent, i);
  if (i == last) return kNoIndex;
  index_of_[id[i]] = i;
  return i;
}

Index Particles::index_of(Id pid) const {
  auto it = index_of_.find(pid);
  return it == index_of_.end() ? kNoIndex : it->second;
}

void Particles::permute(const std::vector<Index>& perm) {
  if (perm.size() != size()) throw std::invalid_argument("permutation size mismatch");
  {
    std::vector<Vec3> t;
    apply_perm(pos, perm, t); apply_perm(pos0, perm, t); apply_perm(vel, perm, t);
    apply_perm(omega, perm, t); apply_perm(force, perm, t); apply_perm(torque, perm, t);
  }
  {
    std::vector<double> t;
    apply_perm(radius, perm, t); apply_perm(density, perm, t); apply_perm(mass, perm, t);
    apply_perm(inv_mass, perm, t); apply_perm(inv_inertia, perm, t); apply_perm(strength, perm, t);
    apply_perm(born, perm, t);
  }
  { std::vector<std::uint16_t> t; apply_perm(material, perm, t); apply_perm(generation, perm, t); }
  { std::vector<std::uint32_t> t; apply_perm(flags, perm, t); }
  { std::vector<Id> t; apply_perm(id, perm, t); apply_perm(parent, perm, t); }
  for (Index k = 0; k < size(); ++k) index_of_[id[k]] = k;
}

void Particles::reserve(std::size_t n) {
  pos.reserve(n); pos0.reserve(n); vel.reserve(n); omega.reserve(n); force.reserve(n); torque.reserve(n);
  radius.reserve(n); density.reserve(n); mass.reserve(n); inv_mass.reserve(n); inv_inertia.reserve(n);
  strength.reserve(n); born.reserve(n); material.reserve(n); generation.reserve(n); flags.reserve(n); id.reserve(n);
  parent.reserve(n);
  index_of_.reserve(n);
}

void Particles::clear() {
  *this = Particles();
}

double Particles::min_radius() const {
  return radius.empty() ? 0.0 : *std::min_element(radius.begin(), radius.end());
}
double Particles::max_radius() const {
  return radius.empty() ? 0.0 : *std::max_element(radius.begin(), radius.end());
}

}  // namespace frmdem
