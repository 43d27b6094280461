check {file}
