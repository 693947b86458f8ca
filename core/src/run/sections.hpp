// The declarations of the run file's sections (what each key is, its unit,
// default and bounds). The loader validates against them and `frmdem schema`
// prints them; internal to libfrmdem.
#pragma once
#include <frmdem/config/params.hpp>

#include <string>
#include <vector>

namespace frmdem::sections {

using Specs = std::vector<config::ParamSpec>;

const Specs& top();
const Specs& material();
const Specs& time_step();
const Specs& neighbor();
const Specs& domain();
const Specs& particles();
const Specs& generate();
const Specs& grading();
const Specs& region();
const Specs& boundary();  // the keys every boundary has besides its plugin's
const Specs& specimen();
const Specs& breakage();
const Specs& plugin_choice();  // breakage.criterion and .layout: the plugin's `type`
const Specs& stage();
const Specs& stage_gravity();
const Specs& stop();
const Specs& settled();
const Specs& grow();
const Specs& stage_output();
const Specs& output();
const Specs& section();
const Specs& voids();
// One declaration per region shape: validate() then rejects the other
// shape's keys as unknown and names the missing ones.
const Specs& voids_region(const std::string& shape);

}  // namespace frmdem::sections
