#pragma once
// The report of a stress campaign: DIR/report.md with its plots in DIR/report/ (PNG), written by
// `stress` and `merge` beside summary.json (docs/stress.md, "The report").

#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "app/stress.hpp"

namespace thorgrasp::app {

/// Writes DIR/report.md and DIR/report/*.png from the aggregate, the episodes' records (their
/// summaries hold the values their random ranges drew) and, for failed seeds re-run with
/// --video-failures, their logs in DIR/videos. `campaign` is DIR/campaign.json's content (the
/// scene and the settings, for the replay commands). Throws std::runtime_error naming a file that
/// cannot be written.
void write_stress_report(const std::filesystem::path& dir, const nlohmann::json& aggregate, const nlohmann::json& campaign,
                         const std::vector<EpisodeRecord>& records);

}  // namespace thorgrasp::app
