// summary.json: a run's headline numbers, gathered from the kernel, the run
// folder's references and the stages (internal to libfrmdem).
#pragma once
#include <frmdem/measure/specimen.hpp>
#include <frmdem/run/spec.hpp>

#include "run/run_checkpoint.hpp"
#include "run/run_folder.hpp"

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace frmdem {

struct SummaryInputs {
  const RunSpec& spec;
  const Simulation& sim;
  const RunFolder& out;
  const std::string& status;
  const std::string& message;
  double wall, particle_steps;
  const nlohmann::json& stages;  // each stage's record
  const RunTimes& times;
};

nlohmann::json run_summary(const SummaryInputs& in);

// Peak and critical state (mean over 29-30 % axial strain, as the paper) of a straining stage.
void summarise_shear(const std::vector<SpecimenRow>& rows, nlohmann::json& out);

}  // namespace frmdem
