// render.hpp: InvalidArgument carries the name of the rejected option, the text
// before the first ": " of its message when that text is a name.
#include "check.hpp"
#include "perspective/render.hpp"

using perspective::InvalidArgument;

TEST(invalid_argument_names_its_field) {
    const InvalidArgument error("reach: must be positive and finite");
    CHECK(error.field() == "reach");
    CHECK(std::string(error.what()) == "reach: must be positive and finite");
    CHECK(InvalidArgument("image_width: the image needs at least one pixel").field() == "image_width");
}

TEST(invalid_argument_without_a_field_name_has_an_empty_field) {
    CHECK(InvalidArgument("the render failed").field().empty());
    CHECK(InvalidArgument("two words: are not a name").field().empty());
    CHECK(InvalidArgument(": nothing before the colon").field().empty());
    CHECK(InvalidArgument("dem:no space after the colon").field().empty());
}
