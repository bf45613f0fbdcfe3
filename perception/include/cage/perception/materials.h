// Materials of a perceived object's parts: from a given label (per part or for the whole
// object), or from a spectral reading through a pluggable classifier interface. No
// spectrometer data ships with the project; NearestSpectrumClassifier works from a reference
// library (CSV) and is tested with a fixture.
//
//   MaterialLabels given = ParseMaterialLabels("handle=plastic,ceramic");  // "ceramic" = default
//   CAGE_RETURN_IF_ERROR(AssignGivenMaterials(*given, &parts));
//
//   auto lib = LoadSpectralLibrary("library.csv");        // material,<wavelength nm>...
//   NearestSpectrumClassifier clf(*lib);
//   auto readings = LoadSpectralReadings("readings.csv");  // part,<wavelength nm>...
//   CAGE_RETURN_IF_ERROR(AssignSpectralMaterials(clf, *readings, &parts));
#pragma once

#include <map>
#include <string>
#include <vector>

#include "cage/kg/status.h"
#include "cage/perception/parts.h"

namespace cage::perception {

// A reflectance spectrum sampled at the given wavelengths.
struct SpectralReading {
  std::vector<double> wavelengths_nm;
  std::vector<double> reflectance;
};

struct MaterialGuess {
  std::string material;  // cage: material local name
  double confidence = 0.0;  // in [0, 1]
};

// The pluggable interface: any classifier turning a spectrum into a material.
class MaterialClassifier {
 public:
  virtual ~MaterialClassifier() = default;
  virtual std::string Name() const = 0;  // used in provenance: "perception:spectral:<name>"
  virtual StatusOr<MaterialGuess> Classify(const SpectralReading& reading) const = 0;
};

// Reference spectra by material.
struct SpectralLibrary {
  std::vector<std::string> materials;
  std::vector<SpectralReading> spectra;
};

// Nearest reference spectrum by cosine similarity after resampling the reading onto the
// reference wavelengths (linear interpolation; readings must cover the reference range).
// Confidence = the margin between the best and second-best similarity, scaled to [0, 1].
class NearestSpectrumClassifier : public MaterialClassifier {
 public:
  explicit NearestSpectrumClassifier(SpectralLibrary library) : library_(std::move(library)) {}
  std::string Name() const override { return "nearest-spectrum"; }
  StatusOr<MaterialGuess> Classify(const SpectralReading& reading) const override;

 private:
  SpectralLibrary library_;
};

// Parses "ceramic" (all parts) and/or "part_or_affordance=material" items, comma separated.
struct MaterialLabels {
  std::string object_default;              // "" = none
  std::map<std::string, std::string> by_part;  // key: part name or affordance
};
StatusOr<MaterialLabels> ParseMaterialLabels(const std::string& text);

// Sets part.material (+ material_source "perception:given-label"). A key naming no part is an
// kInvalidArgument error (a typo should not pass silently).
Status AssignGivenMaterials(const MaterialLabels& labels, PartSegmentation* parts);

// CSV: header `material,<nm>,<nm>...`, one row per reference material.
StatusOr<SpectralLibrary> LoadSpectralLibrary(const std::string& path);
// CSV: header `part,<nm>,<nm>...`, one row per measured part (part name or affordance).
StatusOr<std::map<std::string, SpectralReading>> LoadSpectralReadings(const std::string& path);
// Classifies each reading and sets the named part's material (source
// "perception:spectral:<classifier name>"). Unknown part names are kInvalidArgument.
Status AssignSpectralMaterials(const MaterialClassifier& classifier,
                               const std::map<std::string, SpectralReading>& readings, PartSegmentation* parts);

}  // namespace cage::perception
