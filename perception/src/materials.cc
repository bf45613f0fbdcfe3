// Material labels (given) and the spectral classifier interface with a nearest-spectrum
// implementation.
#include "cage/perception/materials.h"

#include "cage/kg/input.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

namespace cage::perception {
namespace {

std::string Trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t\r\n");
  return s.substr(a, b - a + 1);
}

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string cell;
  while (std::getline(ss, cell, ',')) out.push_back(Trim(cell));
  return out;
}

// Reads `key,<nm>...` CSVs into (key, spectrum) rows.
StatusOr<std::vector<std::pair<std::string, SpectralReading>>> LoadSpectraCsv(const std::string& path,
                                                                               const std::string& key) {
  CAGE_ASSIGN_OR_RETURN(const std::string text, kg::ReadInputFile(path, kg::InputKind::kCapture));
  std::istringstream in(text);
  std::string line;
  if (!std::getline(in, line)) return ParseError(path + ": empty file");
  const auto header = SplitCsv(line);
  if (header.size() < 3 || header[0] != key) {
    return ParseError(path + ":1: expected header '" + key + ",<wavelength nm>,...' with at least two wavelengths");
  }
  std::vector<double> wl;
  for (size_t k = 1; k < header.size(); ++k) {
    char* end = nullptr;
    const double w = std::strtod(header[k].c_str(), &end);
    if (end == header[k].c_str() || !std::isfinite(w)) return ParseError(path + ":1: bad wavelength '" + header[k] + "'");
    if (!wl.empty() && w <= wl.back()) return ParseError(path + ":1: wavelengths must increase");
    wl.push_back(w);
  }
  std::vector<std::pair<std::string, SpectralReading>> rows;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (Trim(line).empty()) continue;
    const auto cells = SplitCsv(line);
    if (cells.size() != header.size()) {
      return ParseError(path + ":" + std::to_string(line_no) + ": expected " + std::to_string(header.size()) + " columns");
    }
    SpectralReading r;
    r.wavelengths_nm = wl;
    for (size_t k = 1; k < cells.size(); ++k) {
      char* end = nullptr;
      const double v = std::strtod(cells[k].c_str(), &end);
      if (end == cells[k].c_str() || !std::isfinite(v)) {
        return ParseError(path + ":" + std::to_string(line_no) + ": bad value '" + cells[k] + "'");
      }
      r.reflectance.push_back(v);
    }
    rows.emplace_back(cells[0], std::move(r));
  }
  if (rows.empty()) return ParseError(path + ": no rows");
  return rows;
}

// Index of the part named `key` (by name first, then by affordance), -1 if none.
int FindPart(const PartSegmentation& parts, const std::string& key) {
  for (size_t k = 0; k < parts.parts.size(); ++k) if (parts.parts[k].name == key) return static_cast<int>(k);
  for (size_t k = 0; k < parts.parts.size(); ++k) if (parts.parts[k].affordance == key) return static_cast<int>(k);
  return -1;
}

}  // namespace

StatusOr<MaterialGuess> NearestSpectrumClassifier::Classify(const SpectralReading& reading) const {
  if (library_.materials.empty()) return FailedPreconditionError("nearest-spectrum: the library is empty");
  if (reading.wavelengths_nm.size() != reading.reflectance.size() || reading.wavelengths_nm.size() < 2) {
    return InvalidArgumentError("spectral reading: need at least two (wavelength, reflectance) samples");
  }
  std::vector<double> sims;
  for (const SpectralReading& ref : library_.spectra) {
    // Resample the reading at the reference wavelengths (linear interpolation).
    double dot = 0, na = 0, nb = 0;
    for (size_t k = 0; k < ref.wavelengths_nm.size(); ++k) {
      const double w = ref.wavelengths_nm[k];
      const auto& wl = reading.wavelengths_nm;
      if (w < wl.front() - 1e-9 || w > wl.back() + 1e-9) {
        return InvalidArgumentError("spectral reading covers " + std::to_string(wl.front()) + ".." + std::to_string(wl.back()) +
                                    " nm but the library needs " + std::to_string(w) + " nm");
      }
      const size_t j = std::min<size_t>(wl.size() - 2, std::upper_bound(wl.begin(), wl.end(), w) - wl.begin() - 1);
      const double f = (w - wl[j]) / (wl[j + 1] - wl[j]);
      const double v = reading.reflectance[j] * (1 - f) + reading.reflectance[j + 1] * f;
      dot += v * ref.reflectance[k];
      na += v * v;
      nb += ref.reflectance[k] * ref.reflectance[k];
    }
    sims.push_back(na > 0 && nb > 0 ? dot / std::sqrt(na * nb) : 0.0);
  }
  const size_t best = std::max_element(sims.begin(), sims.end()) - sims.begin();
  double second = -1;
  for (size_t k = 0; k < sims.size(); ++k) if (k != best) second = std::max(second, sims[k]);
  MaterialGuess g;
  g.material = library_.materials[best];
  // Cosine similarities of reflectance spectra are all close to 1; the margin over the
  // runner-up is what says how sure the match is (x20 maps a 0.05 margin to certainty).
  g.confidence = sims.size() == 1 ? sims[best] : std::clamp((sims[best] - second) * 20.0, 0.0, 1.0);
  return g;
}

StatusOr<MaterialLabels> ParseMaterialLabels(const std::string& text) {
  MaterialLabels out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    item = Trim(item);
    if (item.empty()) continue;
    const size_t eq = item.find('=');
    if (eq == std::string::npos) {
      if (!out.object_default.empty()) return InvalidArgumentError("materials: two default materials given: '" + text + "'");
      out.object_default = item;
      continue;
    }
    const std::string key = Trim(item.substr(0, eq)), value = Trim(item.substr(eq + 1));
    if (key.empty() || value.empty()) return InvalidArgumentError("materials: expected part=material, got '" + item + "'");
    out.by_part[key] = value;
  }
  return out;
}

Status AssignGivenMaterials(const MaterialLabels& labels, PartSegmentation* parts) {
  for (const auto& [key, material] : labels.by_part) {
    if (FindPart(*parts, key) < 0) {
      std::string names;
      for (const Part& p : parts->parts) names += (names.empty() ? "" : ", ") + p.name;
      return InvalidArgumentError("materials: no part named '" + key + "' (parts: " + names + ")");
    }
  }
  for (Part& p : parts->parts) {
    std::string m = labels.object_default;
    if (auto it = labels.by_part.find(p.affordance); it != labels.by_part.end()) m = it->second;
    if (auto it = labels.by_part.find(p.name); it != labels.by_part.end()) m = it->second;
    if (m.empty()) continue;
    p.material = m;
    p.material_source = "perception:given-label";
  }
  return Status::Ok();
}

StatusOr<SpectralLibrary> LoadSpectralLibrary(const std::string& path) {
  CAGE_ASSIGN_OR_RETURN(auto rows, LoadSpectraCsv(path, "material"));
  SpectralLibrary lib;
  for (auto& [name, r] : rows) {
    lib.materials.push_back(name);
    lib.spectra.push_back(std::move(r));
  }
  return lib;
}

StatusOr<std::map<std::string, SpectralReading>> LoadSpectralReadings(const std::string& path) {
  CAGE_ASSIGN_OR_RETURN(auto rows, LoadSpectraCsv(path, "part"));
  std::map<std::string, SpectralReading> out;
  for (auto& [name, r] : rows) {
    if (out.count(name)) return ParseError(path + ": part '" + name + "' measured twice");
    out[name] = std::move(r);
  }
  return out;
}

Status AssignSpectralMaterials(const MaterialClassifier& classifier,
                               const std::map<std::string, SpectralReading>& readings, PartSegmentation* parts) {
  for (const auto& [key, reading] : readings) {
    const int k = FindPart(*parts, key);
    if (k < 0) return InvalidArgumentError("spectral reading for unknown part '" + key + "'");
    auto guess = classifier.Classify(reading);
    if (!guess.ok()) return guess.status().WithContext("part '" + key + "'");
    parts->parts[k].material = guess->material;
    parts->parts[k].material_source = "perception:spectral:" + classifier.Name();
  }
  return Status::Ok();
}

}  // namespace cage::perception
