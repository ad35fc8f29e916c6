// The study database: exact round trip of values and results, fingerprint check, interrupted
// points, a locked database.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "study/store.hpp"

using namespace prestretch::study;
using prestretch::fe_backend::Evaluation;
using prestretch::fe_backend::Status;
namespace fs = std::filesystem;

namespace {
fs::path fresh_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("prestretch-store-" + name + "-" + std::to_string(getpid()));
  fs::remove_all(d);
  return d;
}
}  // namespace

TEST(Store, RoundTripIsExactAndSurvivesReopen) {
  const auto dir = fresh_dir("roundtrip");
  const double third = 1.0 / 3.0, tiny = 4.9406564584124654e-324, pi = M_PI;
  {
    auto store = Store::open(dir, "abc123", {{"name", "t"}});
    const auto ids = store.add_points("doe", {{{"a", third}, {"b", tiny}}, {{"a", -pi}, {"b", 1e300}}});
    ASSERT_EQ(ids.size(), 2u);
    store.mark_running(ids[0], "hostA");
    Evaluation ev;
    ev.responses = {{"y", std::nextafter(1.0, 2.0)}};
    ev.diagnostics = {{"iterations", 12}};
    ev.wall_seconds = 0.25;
    store.finish(ids[0], ev, "hostA");
    store.mark_running(ids[1], "hostA");
    Evaluation bad;
    bad.status = Status::failed;
    bad.message = "exit status 3";
    store.finish(ids[1], bad, "hostA");
  }
  auto store = Store::open(dir, "abc123", {});
  EXPECT_EQ(store.fingerprint(), "abc123");
  EXPECT_EQ(store.definition().at("name"), "t");
  const auto pts = store.points();
  ASSERT_EQ(pts.size(), 2u);
  EXPECT_EQ(pts[0].values.at("a"), third);  // bit-exact, not approximately
  EXPECT_EQ(pts[0].values.at("b"), tiny);
  EXPECT_EQ(pts[1].values.at("a"), -pi);
  EXPECT_EQ(pts[0].status, PointStatus::done);
  EXPECT_EQ(pts[0].responses.at("y"), std::nextafter(1.0, 2.0));
  EXPECT_EQ(pts[0].diagnostics.at("iterations"), 12);
  EXPECT_EQ(pts[0].attempts, 1);
  EXPECT_EQ(pts[0].host, "hostA");
  EXPECT_DOUBLE_EQ(pts[0].wall_seconds, 0.25);
  EXPECT_EQ(pts[1].status, PointStatus::failed);
  EXPECT_EQ(pts[1].message, "exit status 3");
  EXPECT_TRUE(pts[1].responses.empty());
  EXPECT_FALSE(pts[0].finished.empty());
  fs::remove_all(dir);
}

TEST(Store, AnotherStudysDatabaseIsRefused) {
  const auto dir = fresh_dir("fingerprint");
  { auto s = Store::open(dir, "aaaa", {}); s.add_points("doe", {{{"x", 1.0}}}); }
  try {
    Store::open(dir, "bbbb", {});
    FAIL() << "opened another study's database";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("belongs to another study"), std::string::npos) << e.what();
  }
  EXPECT_EQ(Store::open(dir, "aaaa", {}).points().size(), 1u);  // untouched
  fs::remove_all(dir);
}

TEST(Store, RefusalNamesWhatDiffersFromTheDatabasesStudy) {
  const auto dir = fresh_dir("differences");
  const nlohmann::json before = {{"doe", {{"points", 10}}}, {"backend", {{"type", "arm"}, {"spec", "arm:coarse"}}}};
  nlohmann::json after = before;
  after["backend"]["model_revision"] = "arm model revision 2: fibre-frame=unstretched (was mesh)";
  { auto s = Store::open(dir, "aaaa", before); }
  try {
    Store::open(dir, "bbbb", after);
    FAIL() << "opened another study's database";
  } catch (const StoreError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("they differ in backend.model_revision (the database: none, now: \"arm model revision 2: "
                       "fibre-frame=unstretched (was mesh)\")"),
              std::string::npos) << msg;
    EXPECT_EQ(msg.find("doe"), std::string::npos) << msg;   // what is the same is not named
  }
  after = before;
  after["doe"]["points"] = 12;
  try {
    Store::open(dir, "cccc", after);
    FAIL() << "opened another study's database";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("they differ in doe (the database: {\"points\":10}, now: {\"points\":12})"),
              std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

TEST(Store, InterruptedPointsGoBackToPendingAndFindByStage) {
  const auto dir = fresh_dir("running");
  auto store = Store::open(dir, "f", {});
  const auto ids = store.add_points("doe", {{{"x", 0.1}}, {{"x", 0.2}}, {{"x", 0.3}}});
  store.mark_running(ids[0], "h");
  store.mark_running(ids[2], "h");
  Evaluation ev;
  ev.responses = {{"y", 2.0}};
  store.finish(ids[2], ev, "h");
  EXPECT_EQ(store.reset_running(), 1);
  EXPECT_EQ(store.point(ids[0])->status, PointStatus::pending);
  EXPECT_EQ(store.point(ids[0])->attempts, 1);
  EXPECT_EQ(store.point(ids[2])->status, PointStatus::done);
  const auto v = store.add_points("verify", {{{"x", 0.5}}}, 4);
  EXPECT_EQ(store.find("verify", 4)->id, v[0]);
  EXPECT_FALSE(store.find("verify", 3).has_value());
  EXPECT_EQ(store.find("doe", 1)->values.at("x"), 0.2);
  fs::remove_all(dir);
}

TEST(Store, LockedDatabaseIsAClearError) {
  const auto dir = fresh_dir("locked");
  { auto s = Store::open(dir, "f", {}); }
  sqlite3* other = nullptr;
  ASSERT_EQ(sqlite3_open((dir / "study.db").c_str(), &other), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(other, "BEGIN EXCLUSIVE", nullptr, nullptr, nullptr), SQLITE_OK);
  try {
    Store::open(dir, "f", {}, StoreOptions{50});
    FAIL() << "opened a locked database";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("locked"), std::string::npos) << e.what();
  }
  sqlite3_exec(other, "ROLLBACK", nullptr, nullptr, nullptr);
  sqlite3_close(other);
  EXPECT_NO_THROW(Store::open(dir, "f", {}));
  fs::remove_all(dir);
}

TEST(Store, UnwritableOrMissingDirIsAClearError) {
  EXPECT_THROW(Store::open_existing("/nonexistent-prestretch-dir"), StoreError);
  if (getuid() != 0) {  // root can write anywhere
    const auto dir = fresh_dir("ro");
    fs::create_directories(dir);
    fs::permissions(dir, fs::perms::owner_read | fs::perms::owner_exec);
    EXPECT_THROW(Store::open(dir, "f", {}), StoreError);
    fs::permissions(dir, fs::perms::owner_all);
    fs::remove_all(dir);
  }
  EXPECT_THROW(Store::open("/proc/prestretch-cannot-create", "f", {}), StoreError);
}
