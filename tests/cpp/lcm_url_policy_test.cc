// Tests of the LCM URL policy (cpp/apps/lcm_url.h) on the shared list
// tests/data/lcm_urls.txt, which tests/python/test_url_policy_list.py also
// runs through retherm.transport.check_lcm_url: both must give every line's
// verdict, and each refusal must say the line's reason.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "lcm_url.h"

namespace retherm::apps {
namespace {

using ::testing::HasSubstr;

struct Case {
  int line = 0;
  std::string verdict;  // ok, bad or memq
  std::string url;
  std::string reason;  // "-" for an allowed URL
  std::string why;
};

// The URL token with its escapes resolved: \xHH, \\ and <empty> (see the file's header).
std::string Unescape(const std::string& token) {
  if (token == "<empty>") return "";
  std::string out;
  for (std::size_t i = 0; i < token.size(); ++i) {
    if (token[i] == '\\' && i + 1 < token.size() && token[i + 1] == '\\') {
      out += '\\';
      ++i;
    } else if (token[i] == '\\' && i + 3 < token.size() && token[i + 1] == 'x') {
      out += static_cast<char>(std::stoi(token.substr(i + 2, 2), nullptr, 16));
      i += 3;
    } else {
      out += token[i];
    }
  }
  return out;
}

std::string Trim(const std::string& s) {
  const std::size_t a = s.find_first_not_of(" \t");
  if (a == std::string::npos) return "";
  return s.substr(a, s.find_last_not_of(" \t") - a + 1);
}

std::vector<Case> ReadCases() {
  std::ifstream f(RETHERM_LCM_URLS_TXT);
  EXPECT_TRUE(f.good()) << "cannot open " << RETHERM_LCM_URLS_TXT;
  std::vector<Case> cases;
  std::string text;
  for (int n = 1; std::getline(f, text); ++n) {
    if (Trim(text).empty() || Trim(text)[0] == '#') continue;
    Case c;
    c.line = n;
    const std::size_t hash = text.find(" # ");
    c.why = hash == std::string::npos ? "" : Trim(text.substr(hash + 3));
    std::istringstream fields(text.substr(0, hash));
    std::string url;
    fields >> c.verdict >> url;
    std::getline(fields, c.reason);
    c.url = Unescape(url);
    c.reason = Trim(c.reason);
    cases.push_back(c);
  }
  return cases;
}

std::string Where(const Case& c) {
  return std::string(RETHERM_LCM_URLS_TXT) + ":" + std::to_string(c.line) + " (" + c.why + ")";
}

TEST(LcmUrlPolicyTest, TheListIsWellFormed) {
  const std::vector<Case> cases = ReadCases();
  EXPECT_GE(cases.size(), 60u);
  for (const Case& c : cases) {
    EXPECT_TRUE(c.verdict == "ok" || c.verdict == "bad" || c.verdict == "memq") << Where(c);
    EXPECT_FALSE(c.reason.empty()) << Where(c);
    EXPECT_EQ(c.reason == "-", c.verdict == "ok") << Where(c);
    EXPECT_FALSE(c.why.empty()) << Where(c) << ": every case says why";
  }
}

TEST(LcmUrlPolicyTest, EveryLineGetsItsVerdictAndReason) {
  for (const Case& c : ReadCases()) {
    const std::string strict = CheckLcmUrl(c.url);
    const std::string with_memq = CheckLcmUrl(c.url, /*allow_memq=*/true);
    if (c.verdict == "ok") {
      EXPECT_EQ(strict, "") << Where(c);
      EXPECT_EQ(with_memq, "") << Where(c);
      continue;
    }
    EXPECT_THAT(strict, HasSubstr(c.reason)) << Where(c);
    if (c.verdict == "memq") {
      EXPECT_EQ(with_memq, "") << Where(c);
    } else {
      EXPECT_EQ(with_memq, strict) << Where(c);
    }
  }
}

TEST(LcmUrlPolicyTest, TheDefaultIsAllowedAndARefusalQuotesTheUrl) {
  EXPECT_EQ(CheckLcmUrl(kDefaultLcmUrl), "");
  EXPECT_EQ(CheckLcmUrl("udpm://239.255.76.67:7667?ttl=1"),
            "LCM URL 'udpm://239.255.76.67:7667?ttl=1' must set ttl=0 so that no packet leaves this host");
}

}  // namespace
}  // namespace retherm::apps
