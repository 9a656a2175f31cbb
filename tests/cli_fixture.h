// The fixture of the command-line tests: runs the real hexrefine binary in a scratch
// directory, and checks that a refused invocation exits 2 with its message on stderr,
// prints nothing on stdout and leaves no file behind.
#pragma once

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <sys/wait.h>
#include <dirent.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "tests/test_files.h"

#ifndef HEXREFINE_BIN
#error "HEXREFINE_BIN must point at the hexrefine executable"
#endif

namespace hexrefine::testing {

struct Result {
    int status;
    std::string out, err;
};

class Cli : public ::testing::Test {
protected:
    void SetUp() override {
        openvdb::initialize();
    }

    std::string path(const std::string& name) const { return dir_ + "/" + name; }

    // status: the exit code, or -1 when a signal ended the run.
    Result run(const std::string& args) { return capture(std::string(HEXREFINE_BIN) + " " + args); }

    // The binary started by bash after `prefix`, which ends with what starts it ("ulimit
    // -f 40; exec", "ulimit -v 3000000; exec timeout 30").
    Result runUnder(const std::string& prefix, const std::string& args) {
        return capture("bash -c '" + prefix + " " + HEXREFINE_BIN + " \"$@\"' x " + args);
    }

    // Files in the work directory other than the inputs the test made.
    std::vector<std::string> leftovers(const std::vector<std::string>& inputs) const {
        std::vector<std::string> found;
        DIR* d = opendir(dir_.c_str());
        while (dirent* e = readdir(d)) {
            const std::string n = e->d_name;
            if (n == "." || n == "..") continue;
            if (std::find(inputs.begin(), inputs.end(), n) == inputs.end()) found.push_back(n);
        }
        closedir(d);
        return found;
    }

    void writeGrid(const std::string& name, openvdb::GridBase::Ptr g) {
        openvdb::io::File(path(name)).write({g});
    }

    // A bad invocation: exit 2, the message on stderr, nothing new in the directory.
    void expectRefused(const std::string& args, const std::string& message) {
        SCOPED_TRACE(args);
        const auto before = leftovers({});
        Result r = run(args);
        EXPECT_EQ(r.status, 2) << r.err;
        EXPECT_NE(r.err.find(message), std::string::npos) << "stderr was: " << r.err;
        EXPECT_EQ(r.out, "");
        EXPECT_EQ(leftovers(before), std::vector<std::string>{});
    }

    hexrefine::testing::TempDir tmp_{"cli"};

    // Any command (a checker script, say), its output captured.
    Result capture(const std::string& command) {
        const std::string out = path("stdout.txt"), err = path("stderr.txt");
        const int rc = std::system((command + " >" + out + " 2>" + err).c_str());
        Result r{WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, readFile(out), readFile(err)};
        std::remove(out.c_str());
        std::remove(err.c_str());
        return r;
    }

protected:
    const std::string dir_ = tmp_.path();
};

}  // namespace hexrefine::testing
