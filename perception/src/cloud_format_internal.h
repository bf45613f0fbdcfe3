// Strict checks of PCD and PLY files before PCL reads them. Internal: include only from
// perception/src/*.cc.
//
// PCL's readers trust their input: a PCD header whose POINTS disagrees with WIDTH x HEIGHT,
// whose COUNT comes after POINTS or whose SIZE does not fit its TYPE makes PCDReader write
// past its buffer; a PLY header line PCL does not know is skipped with a warning, and the
// properties that follow it can then trip an assert inside PLYReader (green and blue without
// red); a bad number becomes NaN or 0 without a word. A crash inside PCL is still a crash of
// CAGE, so LoadCloudFile hands PCL only files that pass these checks: the well-formed subset
// of both formats that PCL reads correctly (docs/perception.md, "Cloud files"), every header
// line known, every number well-formed and in range, the data exactly as long as the header
// says. Anything else is kParseError naming the file, the line (or byte offset) and why.
//
//   CAGE_RETURN_IF_ERROR(CheckPcdFile(bytes, path));   // then pcl::PCDReader reads `path`
//
// Thread safety: pure functions.
#pragma once

#include <string>
#include <string_view>

#include "cage/kg/status.h"

namespace cage::perception::internal {

// `bytes`: the whole file; `path` only names it in errors.
Status CheckPcdFile(std::string_view bytes, const std::string& path);
Status CheckPlyFile(std::string_view bytes, const std::string& path);

}  // namespace cage::perception::internal
