// The web inspector in a real browser: Debian's headless Chromium, driven through chromedriver
// (W3C WebDriver, spoken with cpp-httplib's client), loads each page of `cage inspect` serving
// SG14000-R with a stored model, asserts on the DOM (an object's parts, a context's ranking, a
// SPARQL query's rows, ...), takes a screenshot and checks it is not blank, and prints how long
// each page took to render: from navigation start to the page's data-ready (app.js), read from
// the page's own performance clock (the target, 300 ms on SG14000-R, is printed against it).
#include <gtest/gtest.h>
#include <httplib.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <string>
#include <thread>

#include "inspect_process.h"
#include "shell.h"
#include "test_data.h"

namespace {

namespace fs = std::filesystem;
using cage::api::testing::InspectProcess;
using cage::api::testing::RunShell;
using nlohmann::json;

const std::string kCage = std::string(CAGE_BINARY_DIR) + "/bin/cage";

std::string Base64Decode(const std::string& in) {
  static const std::string kChars = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  int bits = 0, value = 0;
  for (char c : in) {
    const size_t d = kChars.find(c);
    if (d == std::string::npos) continue;  // '=' and line breaks
    value = (value << 6) | static_cast<int>(d);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out += static_cast<char>((value >> bits) & 0xFF);
    }
  }
  return out;
}

// chromedriver on a free port, and one headless Chromium session through it.
class Browser {
 public:
  Browser() {
    int out[2];
    if (pipe(out) != 0) return;
    pid_ = fork();
    if (pid_ == 0) {
      dup2(out[1], 1);
      dup2(out[1], 2);
      execlp("chromedriver", "chromedriver", "--port=0", static_cast<char*>(nullptr));
      _exit(127);
    }
    close(out[1]);
    FILE* f = fdopen(out[0], "r");
    char line[1024];
    while (f && std::fgets(line, sizeof line, f)) {
      const std::string l = line;
      const size_t at = l.find("started successfully on port ");
      if (at != std::string::npos) {
        port_ = std::stoi(l.substr(at + 29));
        break;
      }
    }
    if (f) std::fclose(f);
    if (port_ == 0) return;
    http_ = std::make_unique<httplib::Client>("127.0.0.1", port_);
    http_->set_read_timeout(60, 0);
    const json caps = {{"capabilities",
                        {{"alwaysMatch",
                          {{"goog:chromeOptions",
                            {{"binary", "/usr/bin/chromium"},
                             {"args", {"--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                                       "--window-size=1280,1000", "--no-first-run", "--disable-extensions"}}}}}}}}};
    for (int attempt = 0; attempt < 50 && session_.empty(); ++attempt) {
      auto r = http_->Post("/session", caps.dump(), "application/json");
      if (r && r->status == 200) session_ = json::parse(r->body)["value"]["sessionId"];
      else std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  ~Browser() {
    if (!session_.empty()) http_->Delete("/session/" + session_);
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      waitpid(pid_, nullptr, 0);
    }
  }
  bool ok() const { return !session_.empty(); }

  json Command(const std::string& method, const std::string& path, const json& body = json::object()) {
    const std::string url = "/session/" + session_ + path;
    auto r = method == "GET" ? http_->Get(url) : http_->Post(url, body.dump(), "application/json");
    if (!r) return {{"error", "no reply from chromedriver"}};
    return json::parse(r->body)["value"];
  }
  void Go(const std::string& url) { Command("POST", "/url", {{"url", url}}); }
  json Eval(const std::string& script) { return Command("POST", "/execute/sync", {{"script", script}, {"args", json::array()}}); }
  // Waits (at most 20 s) until the page says it is drawn.
  bool WaitReady() {
    for (int i = 0; i < 400; ++i) {
      if (Eval("return document.body && document.body.dataset.ready") == "1") return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
  }
  cv::Mat Screenshot() {
    const std::string png = Base64Decode(Command("GET", "/screenshot").get<std::string>());
    return cv::imdecode(std::vector<uchar>(png.begin(), png.end()), cv::IMREAD_COLOR);
  }

 private:
  pid_t pid_ = -1;
  int port_ = 0;
  std::unique_ptr<httplib::Client> http_;
  std::string session_;
};

// Not blank: enough pixels away from the page's background colour, and more than a few colours.
void ExpectNotBlank(const cv::Mat& shot, const std::string& name) {
  ASSERT_FALSE(shot.empty()) << name << ": the screenshot did not decode";
  const cv::Vec3b background = shot.at<cv::Vec3b>(shot.rows - 1, shot.cols - 1);
  size_t differing = 0;
  std::set<int> colours;
  for (int y = 0; y < shot.rows; y += 2)
    for (int x = 0; x < shot.cols; x += 2) {
      const cv::Vec3b p = shot.at<cv::Vec3b>(y, x);
      if (cv::norm(p, background, cv::NORM_L1) > 30) ++differing;
      if (colours.size() < 1000) colours.insert(p[0] << 16 | p[1] << 8 | p[2]);
    }
  const double share = static_cast<double>(differing) / (shot.rows * shot.cols / 4.0);
  EXPECT_GT(share, 0.03) << name << ": only " << share * 100 << "% of the screenshot differs from the background";
  EXPECT_GT(colours.size(), 20u) << name;
}

TEST(InspectorInBrowser, EveryPageRendersItsContentOnSg14000) {
  CAGE_REQUIRE_DATA(cage::testing::Sg14000Dir() + "/labels.csv", "SG14000-R");
  ASSERT_EQ(RunShell("command -v chromedriver && test -x /usr/bin/chromium").code, 0)
      << "chromium and chromium-driver are needed (scripts/deps.sh installs them)";
  const fs::path dir = fs::temp_directory_path() / ("cage_inspect_browser_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const std::string db = (dir / "sg.db").string(), model = (dir / "sg.model").string();
  ASSERT_EQ(RunShell(kCage + " graph import --store " + db + " --sg14000 " + cage::testing::Sg14000Dir() + " --assign-grasp-parts").code, 0);
  ASSERT_EQ(RunShell(kCage + " train --store " + db + " --out " + model + " --epochs 5").code, 0);
  ASSERT_EQ(RunShell(kCage + " graph models --store " + db + " --put " + model).code, 0);
  InspectProcess server(kCage, {"--store", db});
  ASSERT_FALSE(server.url().empty()) << server.first_line();
  Browser browser;
  ASSERT_TRUE(browser.ok()) << "no WebDriver session (chromedriver + chromium)";

  struct Page {
    std::string name, hash;
    std::string count_selector;  // rows that must be there
    size_t at_least;
    std::string text;            // text the page must show
  };
  const std::string sparql = "PREFIX cage: <https://w3id.org/cage/ns#> SELECT ?o ?c WHERE { ?o cage:instanceOf ?c } ORDER BY ?o";
  const Page pages[] = {
      {"search", "#/search/bottle", "#search-results tbody tr", 6, "cage:bottle"},
      {"object", "#/node/cage:sg14000_obj_3", "#parts tbody tr", 1, "sg14000:objects.csv"},
      {"object grasps", "#/node/cage:sg14000_obj_3", "#grasps tbody tr", 20, "rule:grasp-geometry-v1"},
      {"object contexts", "#/node/cage:sg14000_obj_3", "#contexts tbody tr", 1, "suitable"},
      {"context ranking", "#/context/cage:sg14000_ctx_pour_3_filled", "#ranking tbody tr", 20, "p(suitable)"},
      {"models", "#/models", "#models tbody tr", 1, "active"},
      {"sparql", "#/sparql/" + httplib::detail::encode_query_param(sparql), "#sparql-results tbody tr", 32, "32 rows"},
  };
  std::string timings;
  for (const Page& page : pages) {
    SCOPED_TRACE(page.name);
    browser.Go("about:blank");
    browser.Go(server.url() + page.hash);
    ASSERT_TRUE(browser.WaitReady()) << "the page did not finish drawing";
    EXPECT_EQ(browser.Eval("return document.getElementById('error') ? document.getElementById('error').textContent : ''"), "");
    const size_t rows = browser.Eval("return document.querySelectorAll('" + page.count_selector + "').length").get<size_t>();
    EXPECT_GE(rows, page.at_least) << page.count_selector;
    const std::string text = browser.Eval("return document.body.innerText");
    EXPECT_NE(text.find(page.text), std::string::npos) << page.text;
    if (std::getenv("CAGE_DEBUG_TIMING"))
      std::printf("%s\n", browser.Eval("return JSON.stringify(performance.getEntriesByType('navigation').concat(performance.getEntriesByType('resource')).map(e => [e.name.slice(-30), Math.round(e.startTime), Math.round(e.responseStart), Math.round(e.duration)]))").dump().c_str());
    const double ms = std::stod(browser.Eval("return document.body.dataset.renderMs").get<std::string>());
    char line[200];
    std::snprintf(line, sizeof line, "  %-16s %8.1f ms%s  (%zu rows of %s)\n", page.name.c_str(), ms,
                  ms <= 300 ? "" : " (over the 300 ms target)", rows, page.count_selector.c_str());
    timings += line;
    // The 300 ms target is a figure this test prints (a shared, loaded machine makes a timed
    // assertion flaky); what fails is ten times it: a page that waits on something (as when
    // every asset was brotli-compressed per request: 1.4 s a page).
    EXPECT_LE(ms, 3000.0) << "a page took over ten times the 300 ms target";
    const cv::Mat shot = browser.Screenshot();
    ExpectNotBlank(shot, page.name);
    if (const char* keep = std::getenv("CAGE_SCREENSHOT_DIR"); keep && !shot.empty()) {  // to look at them
      std::string file = page.name;
      std::replace(file.begin(), file.end(), ' ', '_');
      cv::imwrite(std::string(keep) + "/" + file + ".png", shot);
    }
  }
  // The neighbourhood view drew its nodes, and a ranked grasp carries its explanation.
  browser.Go(server.url() + "#/node/cage:sg14000_obj_3");
  ASSERT_TRUE(browser.WaitReady());
  EXPECT_GE(std::stoi(browser.Eval("return document.getElementById('graph').dataset.nodes").get<std::string>()), 20);
  browser.Go(server.url() + "#/context/cage:sg14000_ctx_pour_3_filled");
  ASSERT_TRUE(browser.WaitReady());
  EXPECT_GE(browser.Eval("return document.querySelectorAll('#ranking .trace').length").get<int>(), 20);
  std::printf("page render times (navigation start to drawn, headless Chromium, SG14000-R):\n%s", timings.c_str());
  server.Stop();
  fs::remove_all(dir);
}

}  // namespace
