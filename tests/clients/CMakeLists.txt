aloft_add_test(cloud_io_test cloud_io_test.cc DEPS aloft::client)
aloft_add_test(mavlink_test mavlink_test.cc DEPS aloft::bridge)
