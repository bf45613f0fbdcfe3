// The inspector's static files (api/web/ and the vendored cytoscape.js), built into the binary
// by api/CMakeLists.txt (cmake/EmbedAssets.cmake): nothing is read or fetched at run time.
#pragma once

#include <string_view>

namespace cage::inspect {

struct Asset {
  std::string_view path;          // "/index.html"
  std::string_view content_type;  // "text/html; charset=utf-8"
  std::string_view body;
};

// The asset served at `path`, nullptr when there is none.
const Asset* FindAsset(std::string_view path);

}  // namespace cage::inspect
