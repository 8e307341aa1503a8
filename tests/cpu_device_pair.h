#pragma once
// Moved into tests/support.h; kept for the test files that still include it by this name.
#include "support.h"
