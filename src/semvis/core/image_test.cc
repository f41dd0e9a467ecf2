#include <gtest/gtest.h>

#include "semvis/core/file.h"
#include "semvis/core/image.h"
#include "semvis/core/image_io.h"

namespace semvis {
namespace {

TEST(Image, IndexingIsRowMajor) {
  ImageU16 image(4, 3, 7);
  image(2, 1) = 42;
  EXPECT_EQ(image.row(1)[2], 42);
  EXPECT_EQ(image.data()[1 * 4 + 2], 42);
  EXPECT_EQ(image.view()(2, 1), 42);
  EXPECT_TRUE(image.Contains(3, 2));
  EXPECT_FALSE(image.Contains(4, 0));
}

TEST(ImageIo, Png16RoundTrip) {
  const auto path = std::filesystem::temp_directory_path() / "semvis_image_test.png";
  ImageU16 image(5, 4);
  for (int v = 0; v < 4; ++v)
    for (int u = 0; u < 5; ++u) image(u, v) = static_cast<std::uint16_t>(1000 * u + 17 * v);
  WriteImage(path, image);
  const GrayImage back = ReadGrayImage(path);
  EXPECT_EQ(back.bit_depth, 16);
  ASSERT_EQ(back.pixels.width(), 5);
  ASSERT_EQ(back.pixels.height(), 4);
  for (int v = 0; v < 4; ++v)
    for (int u = 0; u < 5; ++u) EXPECT_EQ(back.pixels(u, v), image(u, v));
  const ImageF32 f = ToFloat(back);
  EXPECT_NEAR(f(4, 3), (4000 + 51) / 65535.0f, 1e-7f);
}

TEST(ImageIo, GarbageFileIsIoError) {
  const auto path = std::filesystem::temp_directory_path() / "semvis_garbage.png";
  WriteFileAtomic(path, std::string_view("not an image"));
  EXPECT_THROW(ReadGrayImage(path), IoError);
}

}  // namespace
}  // namespace semvis
