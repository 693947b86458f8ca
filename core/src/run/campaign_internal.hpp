// What the campaign's files share (internal to libfrmdem).
#pragma once
#include <frmdem/run/campaign.hpp>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <optional>
#include <string>

namespace frmdem::campaign {

// A `none` run has no breakage section to set.
bool applies(const CampaignRun& run, const std::string& key);
// A run folder's summary.json, if whole.
std::optional<nlohmann::json> read_summary(const std::filesystem::path& folder);
std::filesystem::path run_folder(const std::filesystem::path& dir, const CampaignRun& r);

}  // namespace frmdem::campaign
