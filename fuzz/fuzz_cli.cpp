// Fuzzes the command-line parser: the input is a command line, one word per line, its
// first word "refine" or "check". Every word list must give a job or a UsageError (or an
// InputError), never a crash, hang or another exception.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/errors.h"
#include "io/cli_args.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::vector<std::string> words(1);
    for (size_t i = 0; i < size; ++i) {
        if (data[i] == '\n') words.emplace_back();
        else words.back() += char(data[i]);
    }
    const std::string cmd = words.front();
    words.erase(words.begin());
    try {
        if (cmd == "check") hexrefine::io::parseCheckArgs(words);
        else hexrefine::io::parseRefineArgs(words);
    } catch (const hexrefine::io::UsageError&) {
    } catch (const hexrefine::InputError&) {
    }
    return 0;
}
