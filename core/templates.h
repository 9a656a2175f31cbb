// templates.h: the refinement templates of two-refinement, as data.
//
// A (sub-)hex is refined according to which of its eight corners are marked in the
// current pass. Each template is stored once in canonical position on the unit cube
// (paper figs. 4-5, the notes' template section) and mapped onto every marked-corner
// pattern it covers by one of the 48 symmetries of the cube. The result is a table of
// 256 cases, one per corner mask, that tests enumerate and the refiners index.
//
// Every new node is a fixed weighted mean of the parent's eight corners (a "recipe",
// weights over 16): edge midpoints, face centres and the cell centre, plus the two
// merged nodes of the 3-template. Positions are therefore exact integers whenever the
// corner keys are multiples of 16, which the callers guarantee.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/key.h"

namespace hexrefine {

// How an output hex was made; written per hex as the "template" field.
enum class HexOrigin : uint8_t {
    Base = 0,       // an untouched base-grid cell
    Uniform = 1,    // a child of the previous level's 1-to-8 split, untouched since
    One = 2,        // made by a 1-template
    Two = 3,        // made by a 2-template
    ThreeKite = 4,  // the kite prism of a 3-template
    ThreeTop = 5,   // the upper hex of a 3-template
    Four = 6,       // made by a 4-template
    Merged = 7,     // a neighbour's hex reshaped by a 3-template merge
};
inline constexpr int kHexOriginCount = 8;
const char* hexOriginName(HexOrigin o);

// Weights (over 16) of the parent's eight corners.
using Recipe = std::array<uint8_t, 8>;

struct ChildSpec {
    std::array<Recipe, 8> v;            // the child's corners, VTK order
    std::array<int8_t, 6> parentFace;   // parent face that contains child face f, or -1
    HexOrigin origin;
};

// The 3-template moves, on the neighbour across parentFace, the midpoint of the
// neighbour's edge on the plane (edgeMid) to M0 and the centre of the shared face
// (faceCentre) to M1.
struct MergeSpec {
    int parentFace;
    Recipe edgeMid, faceCentre, m0, m1;
};

enum class CaseKind : int8_t { Invalid = -1, Keep = 0, One = 1, Two = 2, Three = 3, Four = 4 };

struct TemplateCase {
    CaseKind kind = CaseKind::Invalid;
    uint8_t untaggedFaces = 0;  // parent faces holding no marked corner (1-/2-templates)
    int planeFace = -1;         // the parent face carrying the marks (3-/4-templates)
    int unmarked = -1;          // 3-template: the unmarked corner U of the plane face
    std::vector<ChildSpec> children;
    std::array<MergeSpec, 2> merge{};  // 3-template only: toward A and toward B
};

// The case for a corner mask (bit i = corner i marked). Keep for 0 and 255.
const TemplateCase& templateCase(uint8_t mask);

// Human-readable description of a mask, for error messages.
std::string describeMask(uint8_t mask);

// Weighted mean of eight exact points with a recipe; throws on inexact division
// (which would mean the key lattice is too coarse, never silently rounds).
Key applyRecipe(const Recipe& r, const std::array<Key, 8>& corners);

}  // namespace hexrefine
