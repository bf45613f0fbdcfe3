# Sourced by the shell data tests: sets `data` to SG14000-R under the shared folder $1, or exits —
# 77 (ctest's skip) when it is absent, 1 when CAGE_REQUIRE_DATA=1 (CI: the data is there, a skip
# would hide a break), as tests/test_data.h does for the C++ tests.
data="$1/datasets/sg14000"
if [ ! -f "$data/labels.csv" ]; then
  if [ "${CAGE_REQUIRE_DATA:-0}" = 1 ]; then
    echo "FAIL: SG14000-R not found at $data and CAGE_REQUIRE_DATA=1"
    exit 1
  fi
  echo "SKIP: SG14000-R not found at $data (needs ../shared beside the repository)"
  exit 77
fi
