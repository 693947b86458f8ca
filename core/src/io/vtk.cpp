// VTK output: particles, wall meshes and force chains as .vtp, the section as
// .vti, time series as .pvd.
// VTK builds and writes every file; nothing here prints XML by hand.
#include <frmdem/measure/fields.hpp>
#include <frmdem/io/vtk.hpp>
#include <frmdem/io/files.hpp>
#include <frmdem/plugin/boundary.hpp>

#include "io/io_internal.hpp"

#include <fmt/format.h>

#include <vtkCellArray.h>
#include <vtkDoubleArray.h>
#include <vtkCellData.h>
#include <vtkErrorCode.h>
#include <vtkFieldData.h>
#include <vtkIdTypeArray.h>
#include <vtkImageData.h>
#include <vtkIndent.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>
#include <vtkTypeInt32Array.h>
#include <vtkTypeInt64Array.h>
#include <vtkTypeUInt8Array.h>
#include <vtkXMLImageDataWriter.h>
#include <vtkXMLDataElement.h>
#include <vtkXMLPolyDataWriter.h>
#include <vtkXMLUtilities.h>

#include <bit>
#include <charconv>
#include <cmath>
#include <set>
#include <sstream>
#include <system_error>

namespace fs = std::filesystem;

namespace frmdem::io {

namespace {

vtkSmartPointer<vtkDoubleArray> vec3_array(const char* name, const std::vector<Vec3>& v) {
  auto a = vtkSmartPointer<vtkDoubleArray>::New();
  a->SetName(name);
  a->SetNumberOfComponents(3);
  a->SetNumberOfTuples(static_cast<vtkIdType>(v.size()));
  for (std::size_t i = 0; i < v.size(); ++i) a->SetTypedTuple(static_cast<vtkIdType>(i), v[i].data());
  return a;
}

template <class Array, class T>
vtkSmartPointer<Array> scalar_array(const char* name, std::span<const T> v) {
  auto a = vtkSmartPointer<Array>::New();
  a->SetName(name);
  a->SetNumberOfComponents(1);
  a->SetNumberOfTuples(static_cast<vtkIdType>(v.size()));
  for (std::size_t i = 0; i < v.size(); ++i) a->SetValue(static_cast<vtkIdType>(i), static_cast<typename Array::ValueType>(v[i]));
  return a;
}

// Ids as signed 64-bit so ParaView can show them; "no particle" (kNoId) is -1.
vtkSmartPointer<vtkTypeInt64Array> id_array(const char* name, const std::vector<Id>& ids) {
  auto a = vtkSmartPointer<vtkTypeInt64Array>::New();
  a->SetName(name);
  a->SetNumberOfTuples(static_cast<vtkIdType>(ids.size()));
  for (std::size_t i = 0; i < ids.size(); ++i)
    a->SetValue(static_cast<vtkIdType>(i), ids[i] == kNoId ? -1 : static_cast<vtkTypeInt64>(ids[i]));
  return a;
}

vtkSmartPointer<vtkPoints> points_of(const std::vector<Vec3>& x) {
  auto pts = vtkSmartPointer<vtkPoints>::New();
  pts->SetDataTypeToDouble();  // full precision: positions differ by far less than float resolves in a large specimen
  pts->SetNumberOfPoints(static_cast<vtkIdType>(x.size()));
  for (std::size_t i = 0; i < x.size(); ++i) pts->SetPoint(static_cast<vtkIdType>(i), x[i].data());
  return pts;
}

// Cells of equal size n from a flat connectivity list.
vtkSmartPointer<vtkCellArray> uniform_cells(vtkIdType n, vtkIdTypeArray* connectivity) {
  const vtkIdType cells = connectivity->GetNumberOfTuples() / n;
  auto offsets = vtkSmartPointer<vtkIdTypeArray>::New();
  offsets->SetNumberOfTuples(cells + 1);
  for (vtkIdType c = 0; c <= cells; ++c) offsets->SetValue(c, c * n);
  auto ca = vtkSmartPointer<vtkCellArray>::New();
  ca->SetData(offsets, connectivity);
  return ca;
}

template <class Writer>
void write_xml(const fs::path& path, vtkDataObject* data, bool binary) {
  const fs::path tmp = temp_path_for(path);
  auto w = vtkSmartPointer<Writer>::New();
  w->SetFileName(tmp.c_str());
  w->SetInputData(data);
  w->SetHeaderTypeToUInt64();  // arrays over 4 GB stay readable
  if (binary) {
    w->SetDataModeToAppended();
    w->EncodeAppendedDataOff();  // raw bytes: a third smaller than base64, read by VTK and ParaView
    w->SetCompressorTypeToZLib();
  } else {
    w->SetDataModeToAscii();
  }
  if (w->Write() != 1 || w->GetErrorCode() != vtkErrorCode::NoError) {
    const std::string reason = vtkErrorCode::GetStringFromErrorCode(w->GetErrorCode());
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw FileError(path, 0, fmt::format("VTK could not write '{}': {}", tmp.string(), reason));
  }
  detail::commit_temp(tmp, path);
}

void write_polydata(const fs::path& path, vtkPolyData* pd, bool binary) {
  write_xml<vtkXMLPolyDataWriter>(path, pd, binary);
}

vtkSmartPointer<vtkDoubleArray> one_value(const char* name, double v) {
  auto a = vtkSmartPointer<vtkDoubleArray>::New();
  a->SetName(name);
  a->SetNumberOfTuples(1);
  a->SetValue(0, v);
  return a;
}

}  // namespace

void write_particles_vtp(const fs::path& path, const Particles& p, const ParticleVtkOptions& opt) {
  const std::size_t n = p.size();
  std::set<std::string> names = {"radius", "velocity", "id", "angular_velocity", "displacement",
                                 "generation", "parent", "force", "material", "strength",
                                 "stress", "stress_p", "stress_q"};
  for (const auto& [name, values] : opt.scalars) {
    if (name.empty()) throw std::invalid_argument("write_particles_vtp " + path.string() + ": a scalar has no name");
    if (!names.insert(name).second)
      throw std::invalid_argument(fmt::format("write_particles_vtp {}: array name '{}' is used twice", path.string(), name));
    if (values.size() != n)
      throw std::invalid_argument(fmt::format("write_particles_vtp {}: scalar '{}' has {} values for {} particles",
                                              path.string(), name, values.size(), n));
  }

  auto pd = vtkSmartPointer<vtkPolyData>::New();
  pd->SetPoints(points_of(p.pos));
  auto conn = vtkSmartPointer<vtkIdTypeArray>::New();
  conn->SetNumberOfTuples(static_cast<vtkIdType>(n));
  for (vtkIdType i = 0; i < static_cast<vtkIdType>(n); ++i) conn->SetValue(i, i);
  pd->SetVerts(uniform_cells(1, conn));

  vtkPointData* pt = pd->GetPointData();
  pt->AddArray(scalar_array<vtkDoubleArray>("radius", std::span<const double>(p.radius)));
  pt->SetActiveScalars("radius");  // ParaView's Point Gaussian glyphs scale by it
  pt->AddArray(vec3_array("velocity", p.vel));
  pt->AddArray(id_array("id", p.id));
  if (opt.angular_velocity) pt->AddArray(vec3_array("angular_velocity", p.omega));
  if (opt.displacement) {
    std::vector<Vec3> d(n);
    for (std::size_t i = 0; i < n; ++i) d[i] = p.pos[i] - p.pos0[i];
    pt->AddArray(vec3_array("displacement", d));
  }
  if (opt.generation)
    pt->AddArray(scalar_array<vtkTypeInt32Array>("generation", std::span<const std::uint16_t>(p.generation)));
  if (opt.parent) pt->AddArray(id_array("parent", p.parent));
  if (opt.force) pt->AddArray(vec3_array("force", p.force));
  if (opt.material)
    pt->AddArray(scalar_array<vtkTypeInt32Array>("material", std::span<const std::uint16_t>(p.material)));
  if (opt.strength) pt->AddArray(scalar_array<vtkDoubleArray>("strength", std::span<const double>(p.strength)));
  if (opt.stress) {
    const auto& st = *opt.stress;
    if (st.size() != n)
      throw std::invalid_argument(fmt::format("write_particles_vtp {}: {} stress tensors for {} particles",
                                              path.string(), st.size(), n));
    auto t = vtkSmartPointer<vtkDoubleArray>::New();
    t->SetName("stress");
    t->SetNumberOfComponents(9);
    t->SetNumberOfTuples(static_cast<vtkIdType>(n));
    std::vector<double> sp(n), sq(n);
    for (std::size_t i = 0; i < n; ++i) {
      const Mat3& m = st[i];
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) t->SetComponent(static_cast<vtkIdType>(i), 3 * r + c, m(r, c));
      const Mat3 sym = 0.5 * (m + m.transpose());
      sp[i] = sym.trace() / 3;
      const Mat3 dev = sym - sp[i] * Mat3::Identity();
      sq[i] = std::sqrt(1.5 * (dev.array() * dev.array()).sum());
    }
    pt->AddArray(t);
    pt->AddArray(scalar_array<vtkDoubleArray>("stress_p", std::span<const double>(sp)));
    pt->AddArray(scalar_array<vtkDoubleArray>("stress_q", std::span<const double>(sq)));
  }
  for (const auto& [name, values] : opt.scalars) pt->AddArray(scalar_array<vtkDoubleArray>(name.c_str(), values));

  write_polydata(path, pd, opt.binary);
}

void write_mesh_vtp(const fs::path& path, const SurfaceMesh& mesh, bool binary) {
  const std::size_t np = mesh.points.size();
  auto conn = vtkSmartPointer<vtkIdTypeArray>::New();
  conn->SetNumberOfTuples(static_cast<vtkIdType>(3 * mesh.triangles.size()));
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      const Index v = mesh.triangles[t][k];
      if (v >= np)
        throw std::invalid_argument(fmt::format("write_mesh_vtp {}: triangle {} uses point {} of {}", path.string(), t, v, np));
      conn->SetValue(static_cast<vtkIdType>(3 * t + k), v);
    }
  auto pd = vtkSmartPointer<vtkPolyData>::New();
  pd->SetPoints(points_of(mesh.points));
  pd->SetPolys(uniform_cells(3, conn));
  write_polydata(path, pd, binary);
}

void write_force_chains_vtp(const fs::path& path, const ForceChains& fc, bool binary) {
  const std::size_t nl = fc.size(), np = fc.points.size();
  for (const std::size_t len : {fc.b.size(), fc.normal_force.size(), fc.tangential_force.size(), fc.strong.size(),
                                fc.kind.size()})
    if (len != nl)
      throw std::invalid_argument(fmt::format("write_force_chains_vtp {}: arrays of {} and {} lines", path.string(),
                                              nl, len));
  auto conn = vtkSmartPointer<vtkIdTypeArray>::New();
  conn->SetNumberOfTuples(static_cast<vtkIdType>(2 * nl));
  for (std::size_t c = 0; c < nl; ++c) {
    if (fc.a[c] >= np || fc.b[c] >= np)
      throw std::invalid_argument(fmt::format("write_force_chains_vtp {}: line {} joins points {} and {} of {}",
                                              path.string(), c, fc.a[c], fc.b[c], np));
    conn->SetValue(static_cast<vtkIdType>(2 * c), fc.a[c]);
    conn->SetValue(static_cast<vtkIdType>(2 * c + 1), fc.b[c]);
  }
  auto pd = vtkSmartPointer<vtkPolyData>::New();
  pd->SetPoints(points_of(fc.points));
  pd->SetLines(uniform_cells(2, conn));
  vtkCellData* cd = pd->GetCellData();
  cd->AddArray(scalar_array<vtkDoubleArray>("normal_force", std::span<const double>(fc.normal_force)));
  cd->SetActiveScalars("normal_force");  // a Tube filter's radius and the default colouring
  cd->AddArray(scalar_array<vtkDoubleArray>("tangential_force", std::span<const double>(fc.tangential_force)));
  cd->AddArray(scalar_array<vtkTypeUInt8Array>("strong", std::span<const std::uint8_t>(fc.strong)));
  cd->AddArray(scalar_array<vtkTypeUInt8Array>("kind", std::span<const std::uint8_t>(fc.kind)));
  pd->GetFieldData()->AddArray(one_value("mean_pair_normal_force", fc.mean_pair_normal_force));
  write_polydata(path, pd, binary);
}

void write_section_vti(const fs::path& path, const SectionField& s, bool binary) {
  const std::size_t n = static_cast<std::size_t>(std::max(0, s.nx)) * static_cast<std::size_t>(std::max(0, s.nz));
  if (s.nx < 1 || s.nz < 1 || s.displacement.size() != n || s.velocity.size() != n || s.weight.size() != n ||
      s.count.size() != n)
    throw std::invalid_argument(fmt::format("write_section_vti {}: a {} x {} grid with {} samples", path.string(), s.nx,
                                            s.nz, s.displacement.size()));
  auto img = vtkSmartPointer<vtkImageData>::New();
  img->SetDimensions(s.nx, 1, s.nz);
  img->SetOrigin(s.x0, s.plane_y, s.z0);
  img->SetSpacing(s.spacing, s.spacing, s.spacing);
  vtkPointData* pt = img->GetPointData();  // VTK's point order, x fastest, is the field's i + nx k
  pt->AddArray(vec3_array("displacement", s.displacement));
  std::vector<double> mag(n);
  for (std::size_t c = 0; c < n; ++c) mag[c] = s.displacement[c].norm();
  pt->AddArray(scalar_array<vtkDoubleArray>("displacement_magnitude", std::span<const double>(mag)));
  pt->SetActiveScalars("displacement_magnitude");
  pt->SetActiveVectors("displacement");
  pt->AddArray(vec3_array("velocity", s.velocity));
  pt->AddArray(scalar_array<vtkDoubleArray>("weight", std::span<const double>(s.weight)));
  pt->AddArray(scalar_array<vtkTypeInt32Array>("count", std::span<const std::int32_t>(s.count)));
  img->GetFieldData()->AddArray(one_value("width", s.width));
  write_xml<vtkXMLImageDataWriter>(path, img, binary);
}

// ---- PVD ---------------------------------------------------------------

PvdSeries::PvdSeries(fs::path pvd_path, bool resume) : path_(std::move(pvd_path)) {
  std::error_code ec;
  if (resume && fs::exists(path_, ec)) {
    vtkSmartPointer<vtkXMLDataElement> root;
    root.TakeReference(vtkXMLUtilities::ReadElementFromFile(path_.c_str()));
    if (!root) throw FileError(path_, 0, "cannot resume: not a readable XML file");
    const char* type = root->GetAttribute("type");
    vtkXMLDataElement* coll = root->FindNestedElementWithName("Collection");
    if (std::string_view(root->GetName()) != "VTKFile" || !type || std::string_view(type) != "Collection" || !coll)
      throw FileError(path_, 0, "cannot resume: not a VTKFile of type Collection");
    for (int k = 0; k < coll->GetNumberOfNestedElements(); ++k) {
      vtkXMLDataElement* ds = coll->GetNestedElement(k);
      if (std::string_view(ds->GetName()) != "DataSet") continue;
      const char* t = ds->GetAttribute("timestep");
      const char* f = ds->GetAttribute("file");
      if (!t || !f) throw FileError(path_, 0, fmt::format("cannot resume: DataSet {} lacks timestep or file", k));
      Entry e{0.0, f, 0};
      const std::string_view ts(t);
      if (std::from_chars(ts.data(), ts.data() + ts.size(), e.time).ec != std::errc{})
        throw FileError(path_, 0, fmt::format("cannot resume: DataSet {} has timestep '{}'", k, ts));
      ds->GetScalarAttribute("part", e.part);
      entries_.push_back(std::move(e));
    }
  }
  write();
}

void PvdSeries::keep_first(std::size_t n) {
  if (n > entries_.size())
    throw FileError(path_, 0, fmt::format("cannot resume: {} datasets, fewer than the {} the checkpoint recorded",
                                          entries_.size(), n));
  entries_.resize(n);
  write();
}

void PvdSeries::add(double time, const fs::path& file, int part) {
  if (!std::isfinite(time))
    throw std::invalid_argument(fmt::format("PvdSeries {}: time {} is not finite", path_.string(), time));
  if (file.empty()) throw std::invalid_argument("PvdSeries " + path_.string() + ": empty file name");
  // ParaView resolves file relative to the .pvd, so the series can be moved as a folder.
  const fs::path rel = file.is_absolute() ? file.lexically_relative(fs::absolute(path_).parent_path()) : file;
  entries_.push_back({time, rel.generic_string(), part});
  write();
}

void PvdSeries::write() const {
  auto root = vtkSmartPointer<vtkXMLDataElement>::New();
  root->SetName("VTKFile");
  root->SetAttribute("type", "Collection");
  root->SetAttribute("version", "0.1");
  root->SetAttribute("byte_order", std::endian::native == std::endian::little ? "LittleEndian" : "BigEndian");
  auto coll = vtkSmartPointer<vtkXMLDataElement>::New();
  coll->SetName("Collection");
  for (const Entry& e : entries_) {
    auto ds = vtkSmartPointer<vtkXMLDataElement>::New();
    ds->SetName("DataSet");
    // Round-trip text, not VTK's 6 digits: steps of 1e-7 s in a 1 s run must stay distinct.
    ds->SetAttribute("timestep", format_double(e.time).c_str());
    // No group attribute: vtkXMLDataElement drops empty values, and ParaView's reader treats a missing group as "".
    ds->SetIntAttribute("part", e.part);
    ds->SetAttribute("file", e.file.c_str());
    coll->AddNestedElement(ds);
  }
  root->AddNestedElement(coll);
  std::ostringstream os;
  os << "<?xml version=\"1.0\"?>\n";
  vtkIndent indent;
  vtkXMLUtilities::FlattenElement(root, os, &indent, /*indent_attributes=*/0);
  write_file_atomic(path_, os.str());
}

}  // namespace frmdem::io
