// A campaign's comparison/: every run's numbers (runs.csv), the paper's
// Tables 3 and 4 side by side per layout, and the critical-state lines.
#include <frmdem/io/files.hpp>
#include <frmdem/measure/critical_state.hpp>
#include <frmdem/run/campaign.hpp>

#include "run/campaign_internal.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <functional>

namespace fs = std::filesystem;

namespace frmdem {

namespace {

// What the comparison reads of one run's summary.json.
struct Row {
  const CampaignRun* run;
  std::string status = "missing";
  double wall = 0, particles = 0, events = 0, unbroken = 0, broken = 0, br = 0, br_present = 0, vloss = 0,
         removed = 0, peak = 0, eps_v = 0, p = 0, q = 0, qp = 0, e = 0, z = 0;
  bool cs = false;
};

double num(const nlohmann::json& j, const char* k) { return j.contains(k) && j[k].is_number() ? double(j[k]) : 0.0; }

Row read_row(const CampaignRun& r, const fs::path& dir) {
  Row w;
  w.run = &r;
  const auto s = campaign::read_summary(campaign::run_folder(dir, r));
  if (!s) return w;
  w.status = s->value("status", "unknown");
  w.wall = num(*s, "wall_seconds");
  w.particles = num(*s, "particles");
  w.unbroken = w.particles;
  if (s->contains("breakage")) {
    const auto& b = (*s)["breakage"];
    w.events = num(b, "events");
    w.unbroken = num(b, "unbroken_originals");
    w.broken = num(b, "fragments");
    w.vloss = num(b, "volume_loss_fraction");
    w.removed = num(b, "removed_fragments");
  }
  if (s->contains("grading")) {
    w.br = num((*s)["grading"], "relative_breakage");
    w.br_present = num((*s)["grading"], "relative_breakage_present");
  }
  if (s->contains("specimen")) {
    const auto& sp = (*s)["specimen"];
    w.peak = num(sp, "peak_stress_ratio");
    w.eps_v = num(sp, "volumetric_strain_end");
    if (sp.contains("critical_state")) {
      const auto& c = sp["critical_state"];
      w.cs = true;
      w.p = num(c, "p");
      w.q = num(c, "q");
      w.qp = num(c, "q_over_p");
      w.e = num(c, "void_ratio");
      w.z = num(c, "mechanical_coordination");
    }
  }
  return w;
}

// Every run, one line each.
void write_runs(const CampaignSpec& spec, const std::vector<Row>& rows, const fs::path& out) {
  std::vector<std::string> head = {"label", "layout", "sigma_3"};
  for (const auto& k : spec.per_pressure_keys) head.push_back(k);  // the settings that varied
  for (const char* h : {"status", "wall_seconds", "particles", "breakage_events", "unbroken_originals", "fragments",
                        "relative_breakage", "relative_breakage_present", "volume_loss_fraction",
                        "removed_fragments", "peak_stress_ratio", "volumetric_strain_end", "p_c", "q_c",
                        "q_over_p_c", "e_c", "coordination_c"})
    head.emplace_back(h);
  io::CsvWriter csv(out / "runs.csv", head);
  for (const Row& w : rows) {
    std::vector<io::CsvCell> c = {io::CsvCell(w.run->label), io::CsvCell(w.run->layout),
                                  io::CsvCell(w.run->pressure)};
    for (const auto& kv : w.run->settings)
      c.emplace_back(campaign::applies(*w.run, kv.first) ? kv.second : std::string());
    for (const io::CsvCell& x :
         {io::CsvCell(w.status), io::CsvCell(w.wall), io::CsvCell(w.particles), io::CsvCell(w.events),
          io::CsvCell(w.unbroken), io::CsvCell(w.broken), io::CsvCell(w.br), io::CsvCell(w.br_present),
          io::CsvCell(w.vloss), io::CsvCell(w.removed), io::CsvCell(w.peak), io::CsvCell(w.eps_v), io::CsvCell(w.p),
          io::CsvCell(w.q), io::CsvCell(w.qp), io::CsvCell(w.e), io::CsvCell(w.z)})
      c.push_back(x);
    csv.row(std::span<const io::CsvCell>(c));
  }
}

// A table with the pressures as rows (campaign order) and the given columns, as .md and .csv.
void write_table(const CampaignSpec& spec, const fs::path& out, const std::string& stem, const std::string& title,
                 const std::vector<std::string>& heads,
                 const std::function<std::vector<std::string>(const std::string&)>& cells) {
  std::vector<std::pair<std::string, double>> pressures;
  for (const CampaignRun& r : spec.runs)
    if (std::find_if(pressures.begin(), pressures.end(), [&](const auto& x) { return x.first == r.pressure_text; }) ==
        pressures.end())
      pressures.emplace_back(r.pressure_text, r.pressure);
  std::string md = "# " + title + "\n\n| sigma_3 |";
  std::string csv = "sigma_3";
  for (const auto& h : heads) {
    md += " " + h + " |";
    csv += "," + h;
  }
  md += "\n|---|";
  for (std::size_t k = 0; k < heads.size(); ++k) md += "---|";
  md += "\n";
  csv += "\n";
  for (const auto& [text, value] : pressures) {
    md += "| " + text + " |";
    csv += fmt::format("{:.9g}", value);
    for (const auto& c : cells(text)) {
      md += " " + c + " |";
      csv += "," + (c == "—" ? std::string() : c);
    }
    md += "\n";
    csv += "\n";
  }
  io::write_file_atomic(out / (stem + ".md"), md);
  io::write_file_atomic(out / (stem + ".csv"), csv);
}

// Tables 3 (B_r) and 4 (broken and unbroken), a pair of columns per layout.
void write_tables(const CampaignSpec& spec, const std::vector<Row>& rows, const fs::path& out) {
  auto find = [&](const std::string& layout, const std::string& p) -> const Row* {
    for (const Row& w : rows)
      if (w.run->layout == layout && w.run->pressure_text == p) return w.status == "completed" ? &w : nullptr;
    return nullptr;
  };
  auto cell = [](const Row* w, double Row::*f, const char* fmt_) {
    return w ? fmt::format(fmt::runtime(fmt_), w->*f) : std::string("—");
  };
  auto pair_of = [&](double Row::*a, double Row::*b, const char* fmt_) {
    return [&, a, b, fmt_](const std::string& p) {
      std::vector<std::string> c;
      for (const auto& l : spec.layouts) {
        const Row* w = find(l, p);
        c.push_back(cell(w, a, fmt_));
        c.push_back(cell(w, b, fmt_));
      }
      return c;
    };
  };
  std::vector<std::string> heads3, heads4;
  for (const auto& l : spec.layouts) {
    heads3.push_back(l + " B_r");
    heads3.push_back(l + " B_r (lost ignored)");
    heads4.push_back(l + " broken");
    heads4.push_back(l + " unbroken");
  }
  write_table(spec, out, "table3", "Relative breakage B_r (Table 3): lost mass as fines, and ignored", heads3,
              pair_of(&Row::br, &Row::br_present, "{:.4f}"));
  write_table(spec, out, "table4", "Broken (fragments) and unbroken (originals left) particles (Table 4)", heads4,
              pair_of(&Row::broken, &Row::unbroken, "{:.0f}"));
}

// Critical-state lines per layout, from the completed runs with a critical state.
void write_csl(const CampaignSpec& spec, const std::vector<Row>& rows, const fs::path& out) {
  std::string md = fmt::format(
      "# Critical-state lines per layout\n\nq = M p through the origin; e_c = e_Gamma - lambda_c (p / p_a)^xi with "
      "p_a = {:.6g} Pa, xi = {:.3g} (Eq. 11). Means over 29-30 % axial strain.\n\n"
      "| layout | runs | M | R^2 (q-p) | e_Gamma | lambda_c | R^2 (e-p) | mean Z_c |\n|---|---|---|---|---|---|---|---|\n",
      spec.p_a, spec.xi);
  std::string csv = "layout,runs,M,r2_q,e_gamma,lambda_c,r2_e,mean_coordination\n";
  for (const auto& l : spec.layouts) {
    std::vector<double> p, q, e;
    double z = 0;
    for (const Row& w : rows)
      if (w.run->layout == l && w.status == "completed" && w.cs) {
        p.push_back(w.p);
        q.push_back(w.q);
        e.push_back(w.e);
        z += w.z;
      }
    if (p.size() < 2) {
      md += fmt::format("| {} | {} | — | — | — | — | — | — |\n", l, p.size());
      csv += fmt::format("{},{},,,,,,\n", l, p.size());
      continue;
    }
    const CriticalStateFit f = fit_critical_state(p, q, e, spec.p_a, spec.xi);
    z /= static_cast<double>(p.size());
    md += fmt::format("| {} | {} | {:.4f} | {:.4f} | {:.4f} | {:.4f} | {:.4f} | {:.3f} |\n", l, p.size(), f.M(),
                      f.q_p.r2, f.e_gamma(), f.lambda(), f.e_p.r2, z);
    csv += fmt::format("{},{},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g}\n", l, p.size(), f.M(), f.q_p.r2, f.e_gamma(),
                       f.lambda(), f.e_p.r2, z);
  }
  io::write_file_atomic(out / "csl.md", md);
  io::write_file_atomic(out / "csl.csv", csv);
}

}  // namespace

void write_campaign_comparison(const CampaignSpec& spec, const fs::path& dir) {
  const fs::path out = dir / "comparison";
  fs::create_directories(out);
  std::vector<Row> rows;
  for (const CampaignRun& r : spec.runs) rows.push_back(read_row(r, dir));
  write_runs(spec, rows, out);
  write_tables(spec, rows, out);
  write_csl(spec, rows, out);
}

}  // namespace frmdem
