// Output files read back the way their users read them: VTK files with
// VTK's own readers, packings and CSVs as text, atomic writes by listing
// the folder.
#include <frmdem/io/packing.hpp>
#include <frmdem/io/vtk.hpp>
#include <frmdem/io/files.hpp>
#include <frmdem/plugin/boundary.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <vtkCellArray.h>
#include <vtkDataArray.h>
#include <vtkIdList.h>
#include <vtkPointData.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>
#include <vtkVariant.h>
#include <vtkXMLDataElement.h>
#include <vtkXMLPolyDataReader.h>
#include <vtkXMLUtilities.h>

#include <unistd.h>

#include <bit>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace frmdem;

namespace {

class IoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir = fs::temp_directory_path() /
          ("frmdem_test_io_" + std::to_string(::getpid()) + "_" + info->test_suite_name() + "_" + info->name());
    fs::remove_all(dir);
    fs::create_directories(dir);
  }
  void TearDown() override { fs::remove_all(dir); }

  std::vector<std::string> files() const {
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path().filename().string());
    std::sort(out.begin(), out.end());
    return out;
  }
  static std::string slurp(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
  }
  static std::vector<std::string> lines(const fs::path& p) {
    std::ifstream in(p);
    std::vector<std::string> out;
    for (std::string l; std::getline(in, l);) out.push_back(l);
    return out;
  }
  static void put(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

  fs::path dir;
};

vtkSmartPointer<vtkPolyData> read_vtp(const fs::path& p) {
  auto r = vtkSmartPointer<vtkXMLPolyDataReader>::New();
  r->SetFileName(p.c_str());
  r->Update();
  EXPECT_EQ(r->GetErrorCode(), 0u) << p;
  vtkSmartPointer<vtkPolyData> out = r->GetOutput();
  return out;
}

vtkSmartPointer<vtkXMLDataElement> read_xml(const fs::path& p) {
  vtkSmartPointer<vtkXMLDataElement> e;
  e.TakeReference(vtkXMLUtilities::ReadElementFromFile(p.c_str()));
  return e;
}

// Three particles with distinct values in every attribute the writers touch.
Particles sample_particles() {
  Particles p;
  ParticleInit a;
  a.pos = Vec3(0.1, -0.2, 1.0 / 3.0);
  a.vel = Vec3(1.5, -2.5, 0.125);
  a.omega = Vec3(10, 20, -30);
  a.radius = 5e-4;
  a.density = 2790;
  a.strength = 5e8;
  a.id = 7;
  p.add(a);
  ParticleInit b = a;
  b.pos = Vec3(-1e-300, 0.0, 12345.678901234567);
  b.vel = Vec3::Zero();
  b.radius = 2.0709e-4;
  b.parent = 7;
  b.generation = 2;
  b.material = 3;
  b.flags = kFlagUnbreakable;
  b.id = (Id{1} << 53) + 1;  // not representable as a double: checks the 64-bit path
  p.add(b);
  ParticleInit c = a;
  c.pos = Vec3(std::nextafter(1.0, 2.0), -0.0, 4.9e-324);
  c.radius = 1.0 / 7.0;
  c.density = 1e-3;
  c.flags = kFlagFixed;
  c.id = 0;
  p.add(c);
  p.pos0[0] = p.pos[0] - Vec3(0.01, 0.02, 0.03);
  p.force[1] = Vec3(1, 2, 3);
  return p;
}

}  // namespace

// ---- Atomic writes -----------------------------------------------------

TEST_F(IoTest, AtomicWriteReplacesFileAndLeavesNoTemporary) {
  const fs::path f = dir / "a.txt";
  io::write_file_atomic(f, "first");
  io::write_file_atomic(f, "second\n");
  EXPECT_EQ(slurp(f), "second\n");
  EXPECT_EQ(files(), std::vector<std::string>{"a.txt"});
  EXPECT_EQ(io::temp_path_for(f).filename().string(), "a.txt.tmp-" + std::to_string(::getpid()));
}

TEST_F(IoTest, AtomicWriteFailureNamesPathAndReason) {
  const fs::path f = dir / "missing" / "a.txt";
  try {
    io::write_file_atomic(f, "x");
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(f.string()), std::string::npos) << what;
    EXPECT_NE(what.find("No such file or directory"), std::string::npos) << what;
  }
}

// ---- Folder locks ------------------------------------------------------

// flock conflicts between open file descriptions, so two locks in this one
// process stand for two processes; the loser's error names the folder.
TEST_F(IoTest, AFolderLockRefusesASecondHolderUntilReleased) {
  {
    const io::FolderLock first(dir, "run folder");
    try {
      const io::FolderLock second(dir, "run folder");
      FAIL() << "a second lock on a held folder was granted";
    } catch (const io::FileError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(dir.string()), std::string::npos) << what;
      EXPECT_NE(what.find("the run folder is in use by another frmdem process"), std::string::npos) << what;
    }
    fs::create_directory(dir / "sub");
    const io::FolderLock inner(dir / "sub", "run folder");  // a folder inside a held one: its own lock
  }
  const io::FolderLock again(dir, "run folder");  // released with the first
  EXPECT_EQ(files(), std::vector<std::string>{"sub"}) << "a lock writes nothing";
  EXPECT_THROW(io::FolderLock(dir / "missing", "run folder"), io::FileError);
}

TEST_F(IoTest, JsonIsPrettyPrintedAndParsesBack) {
  nlohmann::json j = {{"B_r", 0.123456789012345678}, {"method", "dfm"}, {"n", {1, 2, 3}}};
  io::write_json_atomic(dir / "summary.json", j);
  const std::string text = slurp(dir / "summary.json");
  EXPECT_NE(text.find("\n  \"method\": \"dfm\""), std::string::npos) << text;
  const auto back = nlohmann::json::parse(text);
  EXPECT_EQ(back["B_r"].get<double>(), 0.123456789012345678);
  EXPECT_EQ(back["n"][2].get<int>(), 3);
  EXPECT_EQ(files(), std::vector<std::string>{"summary.json"});
}

// ---- CSV ---------------------------------------------------------------

TEST_F(IoTest, CsvWritesHeaderAndRowsInRoundTripPrecision) {
  const fs::path f = dir / "timeseries.csv";
  {
    io::CsvWriter w(f, {"time", "q", "label", "step"});
    w.row({0.1, 1.0 / 3.0, "dfm, 100 kPa", std::size_t{42}});
    const std::vector<double> v = {1e-7, -0.0, 2.5, 1e300};
    w.row(v);
    w.row({1.0, 2.0, "say \"hi\"", -3});
    EXPECT_EQ(w.rows_written(), 3u);
  }
  const auto l = lines(f);
  ASSERT_EQ(l.size(), 4u);
  EXPECT_EQ(l[0], "time,q,label,step");
  EXPECT_EQ(l[1], "0.1,0.3333333333333333,\"dfm, 100 kPa\",42");
  EXPECT_EQ(l[2], "1e-07,-0,2.5,1e+300");
  EXPECT_EQ(l[3], "1,2,\"say \"\"hi\"\"\",-3");
  EXPECT_EQ(std::strtod("0.3333333333333333", nullptr), 1.0 / 3.0);
}

TEST_F(IoTest, CsvFlushesEveryRowAndRefusesWrongWidth) {
  const fs::path f = dir / "t.csv";
  io::CsvWriter w(f, {"a", "b"});
  w.row({1.0, 2.0});
  // Read while the writer is still open: the row is already in the file.
  EXPECT_EQ(slurp(f), "a,b\n1,2\n");
  try {
    w.row({1.0, 2.0, 3.0});
    FAIL() << "expected an error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("row 2 has 3 cells but the header has 2 columns"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(w.row(std::vector<double>{1.0}), std::invalid_argument);
  EXPECT_EQ(slurp(f), "a,b\n1,2\n");  // nothing of the bad rows reached the file
}

TEST_F(IoTest, CsvAppendContinuesAndDropsARowCutByACrash) {
  const fs::path f = dir / "t.csv";
  put(f, "a,b\n1,2\n3,");  // the last row was being written when the run died
  {
    io::CsvWriter w(f, {"a", "b"}, io::CsvWriter::Mode::append);
    w.row({5.0, 6.0});
  }
  EXPECT_EQ(slurp(f), "a,b\n1,2\n5,6\n");
  EXPECT_THROW(io::CsvWriter(f, {"a", "c"}, io::CsvWriter::Mode::append), io::FileError);
  io::CsvWriter fresh(dir / "new.csv", {"x"}, io::CsvWriter::Mode::append);
  EXPECT_EQ(slurp(dir / "new.csv"), "x\n");
}

// ---- VTK particles -----------------------------------------------------

TEST_F(IoTest, ParticlesVtpReadsBackWithVtkReader) {
  const Particles p = sample_particles();
  const std::vector<double> q = {1.5, -2.0, 3.25};
  io::ParticleVtkOptions opt;
  opt.angular_velocity = opt.parent = opt.force = opt.material = opt.strength = true;
  opt.scalars = {{"q", q}};
  const fs::path f = dir / "particles_000001.vtp";
  io::write_particles_vtp(f, p, opt);
  EXPECT_EQ(files(), std::vector<std::string>{"particles_000001.vtp"});  // the temporary was renamed

  auto pd = read_vtp(f);
  ASSERT_EQ(pd->GetNumberOfPoints(), 3);
  EXPECT_EQ(pd->GetNumberOfVerts(), 3);
  EXPECT_EQ(pd->GetNumberOfCells(), 3);
  for (vtkIdType i = 0; i < 3; ++i) {
    double x[3];
    pd->GetPoint(i, x);
    EXPECT_EQ(x[0], p.pos[i].x());
    EXPECT_EQ(x[1], p.pos[i].y());
    EXPECT_EQ(x[2], p.pos[i].z());
  }
  vtkPointData* pt = pd->GetPointData();
  for (const char* name : {"radius", "velocity", "id", "angular_velocity", "displacement", "generation", "parent",
                           "force", "material", "strength", "q"})
    ASSERT_NE(pt->GetArray(name), nullptr) << name;
  EXPECT_EQ(pt->GetNumberOfArrays(), 11);
  EXPECT_EQ(pt->GetArray("radius")->GetTuple1(1), 2.0709e-4);
  EXPECT_EQ(pt->GetArray("radius")->GetTuple1(2), 1.0 / 7.0);
  EXPECT_EQ(pt->GetArray("velocity")->GetNumberOfComponents(), 3);
  EXPECT_EQ(pt->GetArray("velocity")->GetComponent(0, 1), -2.5);
  EXPECT_EQ(pt->GetArray("velocity")->GetComponent(0, 2), 0.125);
  vtkAbstractArray* ids = pt->GetAbstractArray("id");
  EXPECT_EQ(ids->GetDataTypeSize(), 8);
  EXPECT_EQ(ids->GetVariantValue(0).ToTypeInt64(), 7);
  EXPECT_EQ(ids->GetVariantValue(1).ToTypeInt64(), (vtkTypeInt64{1} << 53) + 1);
  EXPECT_EQ(ids->GetVariantValue(2).ToTypeInt64(), 0);
  EXPECT_EQ(pt->GetAbstractArray("parent")->GetVariantValue(0).ToTypeInt64(), -1);
  EXPECT_EQ(pt->GetAbstractArray("parent")->GetVariantValue(1).ToTypeInt64(), 7);
  EXPECT_EQ(pt->GetArray("generation")->GetTuple1(1), 2);
  EXPECT_EQ(pt->GetArray("material")->GetTuple1(1), 3);
  EXPECT_EQ(pt->GetArray("angular_velocity")->GetComponent(0, 2), -30);
  EXPECT_EQ(pt->GetArray("displacement")->GetComponent(0, 0), p.pos[0].x() - p.pos0[0].x());
  EXPECT_EQ(pt->GetArray("displacement")->GetComponent(0, 2), p.pos[0].z() - p.pos0[0].z());
  EXPECT_NEAR(pt->GetArray("displacement")->GetComponent(0, 2), 0.03, 1e-15);
  EXPECT_EQ(pt->GetArray("displacement")->GetComponent(1, 0), 0.0);
  EXPECT_EQ(pt->GetArray("force")->GetComponent(1, 2), 3.0);
  EXPECT_EQ(pt->GetArray("strength")->GetTuple1(2), 5e8);
  EXPECT_EQ(pt->GetArray("q")->GetTuple1(2), 3.25);
}

TEST_F(IoTest, ParticlesVtpDefaultsAsciiAndEmpty) {
  const Particles p = sample_particles();
  io::ParticleVtkOptions opt;
  opt.binary = false;
  io::write_particles_vtp(dir / "a.vtp", p, opt);
  EXPECT_NE(slurp(dir / "a.vtp").find("format=\"ascii\""), std::string::npos);
  auto pd = read_vtp(dir / "a.vtp");
  vtkPointData* pt = pd->GetPointData();
  // Defaults: radius, velocity, id, displacement, generation.
  EXPECT_EQ(pt->GetNumberOfArrays(), 5);
  EXPECT_EQ(pt->GetArray("parent"), nullptr);
  EXPECT_EQ(pt->GetAbstractArray("id")->GetVariantValue(0).ToTypeInt64(), 7);
  EXPECT_DOUBLE_EQ(pd->GetPoint(1)[2], 12345.678901234567);

  io::write_particles_vtp(dir / "empty.vtp", Particles{});
  auto e = read_vtp(dir / "empty.vtp");
  EXPECT_EQ(e->GetNumberOfPoints(), 0);
  ASSERT_NE(e->GetPointData()->GetArray("radius"), nullptr);
}

TEST_F(IoTest, ParticlesVtpRefusesBadScalars) {
  const Particles p = sample_particles();
  const std::vector<double> two = {1, 2}, three = {1, 2, 3};
  io::ParticleVtkOptions opt;
  opt.scalars = {{"q", two}};
  EXPECT_THROW(io::write_particles_vtp(dir / "a.vtp", p, opt), std::invalid_argument);
  opt.scalars = {{"radius", three}};
  EXPECT_THROW(io::write_particles_vtp(dir / "a.vtp", p, opt), std::invalid_argument);
  EXPECT_TRUE(files().empty());
}

TEST_F(IoTest, VtkWriteFailureNamesPath) {
  const fs::path f = dir / "no_such_dir" / "p.vtp";
  vtkObject::GlobalWarningDisplayOff();  // VTK's own report of the same failure would only clutter the test log
  struct Restore { ~Restore() { vtkObject::GlobalWarningDisplayOn(); } } restore;
  try {
    io::write_particles_vtp(f, sample_particles());
    FAIL() << "expected an error";
  } catch (const io::FileError& e) {
    EXPECT_EQ(e.path(), f);
    EXPECT_NE(std::string(e.what()).find(f.string()), std::string::npos);
  }
}

// ---- VTK mesh ----------------------------------------------------------

TEST_F(IoTest, MeshVtpReadsBackTriangles) {
  SurfaceMesh m;
  m.points = {Vec3(0, 0, 0), Vec3(0.05, 0, 0), Vec3(0.05, 0.05, 0.1), Vec3(0, 0.05, 0.1)};
  m.triangles = {{0, 1, 2}, {0, 2, 3}};
  io::write_mesh_vtp(dir / "wall.vtp", m);
  auto pd = read_vtp(dir / "wall.vtp");
  ASSERT_EQ(pd->GetNumberOfPoints(), 4);
  EXPECT_EQ(pd->GetNumberOfPolys(), 2);
  EXPECT_EQ(pd->GetNumberOfVerts(), 0);
  EXPECT_EQ(pd->GetPoint(2)[0], 0.05);
  EXPECT_EQ(pd->GetPoint(2)[2], 0.1);
  auto ids = vtkSmartPointer<vtkIdList>::New();
  pd->GetCellPoints(1, ids);
  ASSERT_EQ(ids->GetNumberOfIds(), 3);
  EXPECT_EQ(ids->GetId(0), 0);
  EXPECT_EQ(ids->GetId(1), 2);
  EXPECT_EQ(ids->GetId(2), 3);

  m.triangles.push_back({0, 1, 4});
  EXPECT_THROW(io::write_mesh_vtp(dir / "bad.vtp", m), std::invalid_argument);
}

// ---- PVD ---------------------------------------------------------------

TEST_F(IoTest, PvdIsValidAfterEveryAdd) {
  const fs::path f = dir / "particles.pvd";
  io::PvdSeries s(f);
  {
    auto root = read_xml(f);
    ASSERT_TRUE(root);
    EXPECT_STREQ(root->GetName(), "VTKFile");
    EXPECT_STREQ(root->GetAttribute("type"), "Collection");
    EXPECT_STREQ(root->GetAttribute("version"), "0.1");
    EXPECT_STREQ(root->GetAttribute("byte_order"), "LittleEndian");
    ASSERT_NE(root->FindNestedElementWithName("Collection"), nullptr);
    EXPECT_EQ(root->FindNestedElementWithName("Collection")->GetNumberOfNestedElements(), 0);
  }
  s.add(0.0, "vtk/p_0.vtp");
  s.add(1e-7, "vtk/p_1.vtp");
  s.add(0.5 + 1e-7, dir / "vtk" / "wall_1.vtp", 1);  // absolute: stored relative to the .pvd
  auto root = read_xml(f);
  ASSERT_TRUE(root);
  vtkXMLDataElement* c = root->FindNestedElementWithName("Collection");
  ASSERT_EQ(c->GetNumberOfNestedElements(), 3);
  vtkXMLDataElement* d1 = c->GetNestedElement(1);
  EXPECT_STREQ(d1->GetName(), "DataSet");
  EXPECT_EQ(std::strtod(d1->GetAttribute("timestep"), nullptr), 1e-7);
  EXPECT_STREQ(d1->GetAttribute("file"), "vtk/p_1.vtp");
  EXPECT_STREQ(d1->GetAttribute("part"), "0");
  vtkXMLDataElement* d2 = c->GetNestedElement(2);
  EXPECT_EQ(std::strtod(d2->GetAttribute("timestep"), nullptr), 0.5 + 1e-7);
  EXPECT_STREQ(d2->GetAttribute("file"), "vtk/wall_1.vtp");
  EXPECT_STREQ(d2->GetAttribute("part"), "1");
  EXPECT_EQ(files(), std::vector<std::string>{"particles.pvd"});

  // A restarted run keeps the earlier entries and adds to them.
  io::PvdSeries r(f, true);
  ASSERT_EQ(r.entries().size(), 3u);
  EXPECT_EQ(r.entries()[2].time, 0.5 + 1e-7);
  EXPECT_EQ(r.entries()[2].part, 1);
  r.add(0.75, "vtk/p_2.vtp");
  EXPECT_EQ(read_xml(f)->FindNestedElementWithName("Collection")->GetNumberOfNestedElements(), 4);
  EXPECT_THROW(r.add(std::nan(""), "x.vtp"), std::invalid_argument);
}

// ---- Packing files -----------------------------------------------------

namespace {
template <class V>
void expect_bits_equal(const std::vector<V>& a, const std::vector<V>& b, const char* what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  ASSERT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(V)), 0) << what;
}
}  // namespace

TEST_F(IoTest, PackingRoundTripIsBitIdentical) {
  Particles p = sample_particles();
  ParticleInit extra;
  extra.radius = 1e-3;
  extra.density = 2790;
  p.add(extra);          // gets id 2^53 + 2
  p.remove(p.size() - 1);  // so the id counter is above every live id
  const Id next = p.next_id();
  ASSERT_EQ(next, (Id{1} << 53) + 3);

  const fs::path f = dir / "packing.csv";
  io::write_packing(f, p, {{"source", "settle.yaml"}, {"time", "0.25"}});
  EXPECT_EQ(files(), std::vector<std::string>{"packing.csv"});
  const auto l = lines(f);
  EXPECT_EQ(l[0], "# format: frmdem-packing 1");
  EXPECT_EQ(l[l.size() - 4], std::string(io::kPackingHeader));

  std::map<std::string, std::string> meta;
  const Particles q = io::read_packing(f, &meta);
  EXPECT_EQ(meta.at("source"), "settle.yaml");
  EXPECT_EQ(meta.at("time"), "0.25");
  EXPECT_EQ(meta.at("particles"), "3");
  EXPECT_EQ(meta.at("frmdem_version"), "0.1.0");
  EXPECT_EQ(q.next_id(), next);

  expect_bits_equal(p.id, q.id, "id");
  expect_bits_equal(p.parent, q.parent, "parent");
  expect_bits_equal(p.pos, q.pos, "pos");
  expect_bits_equal(p.vel, q.vel, "vel");
  expect_bits_equal(p.omega, q.omega, "omega");
  expect_bits_equal(p.radius, q.radius, "radius");
  expect_bits_equal(p.density, q.density, "density");
  expect_bits_equal(p.strength, q.strength, "strength");
  expect_bits_equal(p.mass, q.mass, "mass");
  expect_bits_equal(p.inv_mass, q.inv_mass, "inv_mass");
  expect_bits_equal(p.material, q.material, "material");
  expect_bits_equal(p.generation, q.generation, "generation");
  expect_bits_equal(p.flags, q.flags, "flags");
  expect_bits_equal(q.pos, q.pos0, "pos0");
  EXPECT_EQ(q.parent[0], kNoId);
  EXPECT_EQ(q.index_of((Id{1} << 53) + 1), 1u);
  EXPECT_TRUE(std::signbit(q.pos[2].y()));  // -0 survives

  // Writing what was read gives the same bytes.
  io::write_packing(dir / "again.csv", q, {{"source", "settle.yaml"}, {"time", "0.25"}});
  EXPECT_EQ(slurp(dir / "again.csv"), slurp(f));
}

TEST_F(IoTest, PackingRefusesReservedOrBadMeta) {
  const Particles p = sample_particles();
  EXPECT_THROW(io::write_packing(dir / "a.csv", p, {{"next_id", "3"}}), std::invalid_argument);
  EXPECT_THROW(io::write_packing(dir / "a.csv", p, {{"a:b", "3"}}), std::invalid_argument);
  EXPECT_THROW(io::write_packing(dir / "a.csv", p, {{"note", "two\nlines"}}), std::invalid_argument);
  EXPECT_TRUE(files().empty());
}

namespace {
// Expects read_packing to fail at the given line with a message containing text.
void expect_packing_error(const fs::path& f, int line, const std::string& text) {
  try {
    io::read_packing(f);
    ADD_FAILURE() << "expected an error reading " << f;
  } catch (const io::FileError& e) {
    EXPECT_EQ(e.line(), line) << e.what();
    EXPECT_NE(e.message().find(text), std::string::npos) << e.what();
    if (line > 0) {
      EXPECT_NE(std::string(e.what()).find(f.string() + ":" + std::to_string(line) + ": "), std::string::npos)
          << e.what();
    }
  }
}
}  // namespace

TEST_F(IoTest, PackingErrorsNameLineAndExpectation) {
  const std::string head = "# source: test\n" + std::string(io::kPackingHeader) + "\n";
  const std::string good = "1,0,0,0,0.001,2790,0,0,0,0,0,0,0,-1,0,0,0\n";
  const fs::path f = dir / "p.csv";

  put(f, head + good + "2,0,0,0,0.001\n");
  expect_packing_error(f, 4, "expected 17 columns, got 5");

  put(f, head + good + "\n2,0,0,0,abc,2790,0,0,0,0,0,0,0,-1,0,0,0\n");
  expect_packing_error(f, 5, "radius: expected a number, got 'abc'");

  put(f, head + "2,0,0,0,-1,2790,0,0,0,0,0,0,0,-1,0,0,0\n");
  expect_packing_error(f, 3, "radius and density must be positive");

  put(f, head + good + good);
  expect_packing_error(f, 4, "duplicate particle id 1");

  put(f, head + "2,0,0,0,1,2790,70000,0,0,0,0,0,0,-1,0,0,0\n");
  expect_packing_error(f, 3, "material: 70000 is above the largest allowed value 65535");

  put(f, "# note\nid,x,y,z,r\n");
  expect_packing_error(f, 2, "expected the header 'id,x,y,z,radius");

  put(f, "# particles: 2\n" + std::string(io::kPackingHeader) + "\n" + good);
  expect_packing_error(f, 0, "says 2 particles but has 1 rows");

  expect_packing_error(dir / "none.csv", 0, "cannot open packing file: No such file or directory");
}

TEST_F(IoTest, PackingWithoutMetaReads) {
  // A packing made by a script: no meta lines, Windows line ends, blanks after commas.
  put(dir / "p.csv", std::string(io::kPackingHeader) + "\r\n5, 1.5,2,3, 0.5,1000,1,0,0,0,0,0,0,4,1,2e6,2\r\n");
  const Particles q = io::read_packing(dir / "p.csv");
  ASSERT_EQ(q.size(), 1u);
  EXPECT_EQ(q.id[0], 5u);
  EXPECT_EQ(q.parent[0], 4u);
  EXPECT_EQ(q.pos[0].x(), 1.5);
  EXPECT_EQ(q.radius[0], 0.5);
  EXPECT_EQ(q.material[0], 1);
  EXPECT_EQ(q.generation[0], 1);
  EXPECT_EQ(q.strength[0], 2e6);
  EXPECT_EQ(q.flags[0], kFlagUnbreakable);
  EXPECT_EQ(q.next_id(), 6u);
}

// ---- Bench scenes ------------------------------------------------------

TEST_F(IoTest, XyzrReadsSpheresAndReportsBadLines) {
  put(dir / "s.xyzr", "# x y z r (m): test scene\n0.001 0.002 0.003 0.0005\n\n-1e-3\t2e-3 3e-3 4e-4  # a tab\n");
  const Particles p = io::read_xyzr(dir / "s.xyzr", 2790);
  ASSERT_EQ(p.size(), 2u);
  EXPECT_EQ(p.id[0], 0u);
  EXPECT_EQ(p.id[1], 1u);
  EXPECT_EQ(p.pos[1], Vec3(-1e-3, 2e-3, 3e-3));
  EXPECT_EQ(p.radius[0], 0.0005);
  EXPECT_EQ(p.density[1], 2790);
  EXPECT_EQ(p.vel[0], Vec3::Zero());

  put(dir / "bad.xyzr", "# c\n0 0 0 1\n0 0 1\n");
  try {
    io::read_xyzr(dir / "bad.xyzr", 2790);
    FAIL() << "expected an error";
  } catch (const io::FileError& e) {
    EXPECT_EQ(e.line(), 3);
    EXPECT_EQ(e.message(), "expected 4 values (x y z r), got 3");
  }
  put(dir / "bad.xyzr", "0 0 0 1\n0 0 x 1\n");
  try {
    io::read_xyzr(dir / "bad.xyzr", 2790);
    FAIL() << "expected an error";
  } catch (const io::FileError& e) {
    EXPECT_EQ(e.line(), 2);
    EXPECT_EQ(e.message(), "z: expected a number, got 'x'");
  }
  EXPECT_THROW(io::read_xyzr(dir / "s.xyzr", 0), std::invalid_argument);
}

TEST_F(IoTest, XyzrReadsTheBenchScene) {
  const fs::path scene = "/work/shared/bench/cylinder30k.xyzr";
  if (!fs::exists(scene)) GTEST_SKIP() << scene << " not present";
  const Particles p = io::read_xyzr(scene, 2790);
  ASSERT_EQ(p.size(), 30000u);  // the bench README's count
  EXPECT_EQ(p.pos[0], Vec3(-0.00259776, 0.00267747, 0.000491192));
  EXPECT_EQ(p.pos[29999], Vec3(-0.0165908, 0.0172645, 0.13451));  // the file's last line
  EXPECT_EQ(p.radius[29999], 0.00105722);
  EXPECT_GE(p.min_radius(), 0.5e-3 * 0.999);
  EXPECT_LE(p.max_radius(), 1.5e-3 * 1.001);
  for (std::size_t i = 0; i < p.size(); ++i) {
    ASSERT_LT(std::hypot(p.pos[i].x(), p.pos[i].y()), 0.025) << i;  // centres inside the cylinder
    ASSERT_GT(p.pos[i].z(), 0.0) << i;                              // and above the floor
  }
}
