aloft_add_test(cloud_io_test cloud_io_test.cc DEPS aloft::client)
