#include "schema.hpp"

#include <frmdem/config/params.hpp>
#include <frmdem/run/spec.hpp>

#include <fmt/format.h>

#include <cctype>

namespace frmdem::app {

namespace {

using config::ParamSpec;

std::string default_text(const ParamSpec& s) {
  if (!s.default_value) return "(required)";
  if (s.default_value->empty()) return "(none)";
  return *s.default_value;
}

// The kind of value, its unit or choices, and its bounds, in few words.
std::string accepts(const ParamSpec& s) {
  using config::Kind;
  const std::string unit = s.unit.empty() ? "" : " " + s.unit;
  std::string what;
  switch (s.kind) {
    case Kind::Quantity: what = s.unit.empty() ? "number" : s.unit; break;
    case Kind::Integer: what = "integer"; break;
    case Kind::String: what = "text"; break;
    case Kind::Bool: what = "true/false"; break;
    case Kind::Choice: what = config::describe(s); break;
    case Kind::QuantityList: what = "list" + (unit.empty() ? "" : " of" + unit); break;
    case Kind::Vector3: what = "[x, y, z]" + unit; break;
    case Kind::Node: what = "block"; break;
  }
  const std::string b = config::bounds_of(s);
  return b.empty() ? what : what + ", " + b;
}

std::string sentence(std::string s) {
  if (!s.empty()) s[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(s[0])));
  return s;
}

std::string specs_text(const std::vector<ParamSpec>& specs, const char* indent) {
  std::string out;
  for (const auto& s : specs) {
    out += fmt::format("{}{:<16} {:<10} default {:<14} {}\n", indent, s.name, s.unit.empty() ? "-" : s.unit,
                       s.default_value ? *s.default_value : "(required)", s.meaning);
    if (s.kind == config::Kind::Choice || s.min || s.max)
      out += fmt::format("{}{:<16} {:<10}         {}\n", indent, "", "", config::describe(s));
  }
  return out;
}

// A table cell: no line breaks, no bare pipes.
std::string cell(std::string s) {
  for (std::size_t k = 0; (k = s.find('|', k)) != std::string::npos; k += 2) s.replace(k, 1, "\\|");
  return s;
}

std::string specs_markdown(const std::vector<ParamSpec>& specs) {
  if (specs.empty()) return "";
  std::string out = "| key | default | value | meaning |\n|---|---|---|---|\n";
  for (const auto& s : specs)
    out += fmt::format("| `{}` | {} | {} | {} |\n", s.name, cell(default_text(s)), cell(accepts(s)), cell(s.meaning));
  return out + "\n";
}

const std::vector<PluginKind>& kinds() {
  static const std::vector<PluginKind> k = {PluginKind::Boundary, PluginKind::Criterion, PluginKind::Layout};
  return k;
}

}  // namespace

std::string schema_markdown(const PluginRegistry& registry) {
  std::string out =
      "# Run-file reference\n\n"
      "Every key of a run file and of each shipped plugin, with its default, what it accepts and what it means. "
      "This page is generated from the declarations in the code by `frmdem schema --markdown` (the test "
      "`Docs.ReferenceMatchesTheCode` fails when they differ); the user guide explains how the sections work "
      "together. Quantities take units (`\"500 MPa\"`, `\"1 mm\"`); a bare number is SI.\n\n"
      "## Sections\n\n";
  for (const SchemaSection& s : run_file_sections()) {
    out += fmt::format("### {}\n\n{}.\n\n", s.path, sentence(s.meaning));
    out += specs_markdown(s.params);
  }
  out += "## Plugins\n\nChosen by `type:` in `boundaries`, `breakage.criterion` and `breakage.layout`; "
         "`frmdem plugins` lists those found on this machine.\n\n";
  for (PluginKind kind : kinds()) {
    for (const auto& p : registry.plugins()) {
      if (p.info.kind != kind) continue;
      out += fmt::format("### {} `{}`\n\n{}\n\n", to_string(kind), p.info.name, p.info.summary);
      if (!p.info.params.empty()) out += "Parameters:\n\n" + specs_markdown(p.info.params);
      if (!p.info.controls.empty())
        out += "Stage settings (`protocol[].boundaries.<name>`):\n\n" + specs_markdown(p.info.controls);
    }
  }
  return out;
}

std::string schema_text(const PluginRegistry& registry) {
  std::string out;
  for (const SchemaSection& s : run_file_sections()) {
    out += fmt::format("{}: {}\n", s.path, s.meaning);
    out += specs_text(s.params, "  ");
  }
  return out + "\n" + plugins_text(registry);
}

std::string plugins_text(const PluginRegistry& registry) {
  std::string out;
  if (registry.plugins().empty()) out += "no plugins found\n";
  for (PluginKind kind : kinds()) {
    for (const auto& p : registry.plugins()) {
      if (p.info.kind != kind) continue;
      out += fmt::format("{} {} (version {}, {})\n  {}\n", to_string(kind), p.info.name, p.info.version,
                         p.path.string(), p.info.summary);
      if (!p.info.params.empty()) out += "  parameters:\n" + specs_text(p.info.params, "    ");
      if (!p.info.controls.empty())
        out += "  stage settings (protocol[].boundaries.<name>):\n" + specs_text(p.info.controls, "    ");
    }
  }
  return out;
}

}  // namespace frmdem::app
